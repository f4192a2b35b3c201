# Rasteriser, track reader, NRRD writer, scenario and `unveil rasterize` tests: synthetic tracks and real samples.
unveil_add_test(unveil_vector_tests
  SOURCES rasterizer_test.cpp readers_test.cpp vtk_polydata_test.cpp streamlines_test.cpp scenarios_test.cpp
  LIBS unveil_vector unveil_app ZLIB::ZLIB nlohmann_json::nlohmann_json)
