# Threat image projection: materials and calibrations, the threat library and its rasteriser, placement,
# compositing on the CPU, the luggage palette and framing of a scan's first view (the DICOS reader and reports are
# tested in tests/io/dicos_test.cpp).
unveil_add_test(unveil_tip_tests
  SOURCES materials_test.cpp threat_model_test.cpp projection_test.cpp composite_test.cpp luggage_look_test.cpp
  LIBS unveil_render unveil_vector ZLIB::ZLIB)
unveil_add_test(unveil_tip_cli_tests SOURCES tip_command_test.cpp LIBS unveil_app unveil_vector)
