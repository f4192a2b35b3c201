# Bag packer tests: placement against the source voxels, determinism, the threat, malformed descriptions.
unveil_add_test(unveil_pack_tests SOURCES pack_test.cpp LIBS unveil_render unveil_vector ZLIB::ZLIB nlohmann_json::nlohmann_json)
unveil_add_test(unveil_pack_cli_tests SOURCES pack_command_test.cpp LIBS unveil_app)
