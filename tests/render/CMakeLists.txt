# Renderer tests: camera, transfer functions, analytic renders, the lens invariants, picking, the lens path, the
# demo bag, the threat-candidate search.
unveil_add_test(unveil_render_tests
  SOURCES camera_test.cpp transfer_function_test.cpp analytic_render_test.cpp lens_invariants_test.cpp
          lens_auto_test.cpp lens_path_test.cpp demo_bag_test.cpp golden_test.cpp backend_jpeg_test.cpp cell_skip_test.cpp
          bounded_march_test.cpp work_estimate_test.cpp render_control_test.cpp volume_tables_test.cpp
          candidates_test.cpp cuda_launch_shape_test.cpp tile_order_test.cpp
  LIBS unveil_render)
