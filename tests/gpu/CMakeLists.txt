# GPU tests: CUDA against the CPU reference; they skip themselves when no device is present.
unveil_add_test(unveil_gpu_tests SOURCES gpu_parity_test.cpp gpu_bounded_test.cpp lens_path_gpu_test.cpp LIBS unveil_render
                LABELS gpu)
unveil_add_test(unveil_vector_gpu_tests SOURCES vector_gpu_test.cpp LIBS unveil_vector LABELS gpu)
unveil_add_test(unveil_tip_gpu_tests SOURCES tip_gpu_test.cpp LIBS unveil_render LABELS gpu)
