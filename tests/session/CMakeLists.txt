# Session library tests without sockets: the controller's view state and pacing, the frame pipeline, picking a lens,
# the render workers and device groups, the lens's automatic path as a session orbits and its path workers, the
# screening audit writer over a real store, the view a volume opens with, a scan's content hash, the
# escapes of untrusted text in audit records, the candidate tour.
unveil_add_test(unveil_session_tests
  SOURCES session_controller_test.cpp frame_pipeline_test.cpp render_service_test.cpp device_groups_test.cpp
          lens_path_session_test.cpp lens_path_service_test.cpp access_test.cpp client_quota_test.cpp
          scan_content_test.cpp
          screening_replay_test.cpp audit_writer_test.cpp default_view_test.cpp
          tip_score_test.cpp screening_terms_test.cpp candidate_tour_test.cpp
  LIBS unveil_session)
