# Rasteriser, track reader, NRRD writer and `unveil rasterize` tests: synthetic tracks and real aircraft samples.
unveil_add_test(unveil_vector_tests
  SOURCES rasterizer_test.cpp readers_test.cpp streamlines_test.cpp
  LIBS unveil_vector unveil_app ZLIB::ZLIB nlohmann_json::nlohmann_json)
