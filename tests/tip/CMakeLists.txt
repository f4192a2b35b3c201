# Threat image projection: materials and calibrations, the threat library and its rasteriser, placement,
# compositing on the CPU, and the DICOS reader and the threat detection reports.
unveil_add_test(unveil_tip_tests
  SOURCES materials_test.cpp threat_model_test.cpp projection_test.cpp composite_test.cpp
  LIBS unveil_render unveil_vector ZLIB::ZLIB)
