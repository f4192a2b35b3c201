# The rooms table of docs/architecture.md as a rule: every include of the sources is one its folder may know, and
# the checker's self-test shows that it reports a forbidden one. Python 3 only (no packages); skipped without it.
find_program(UNVEIL_ROOMS_PYTHON NAMES python3)
set(rooms_checker ${CMAKE_CURRENT_SOURCE_DIR}/check_rooms.py)

if(UNVEIL_ROOMS_PYTHON)
  add_test(NAME rooms_includes COMMAND ${UNVEIL_ROOMS_PYTHON} ${rooms_checker} ${PROJECT_SOURCE_DIR})
  add_test(NAME rooms_checker_self_test
           COMMAND ${UNVEIL_ROOMS_PYTHON} ${rooms_checker} ${PROJECT_SOURCE_DIR} --self-test)
else()
  add_test(NAME rooms_includes COMMAND sh -c "echo 'skipped: python3 is not installed'; exit 77")
  add_test(NAME rooms_checker_self_test COMMAND sh -c "echo 'skipped: python3 is not installed'; exit 77")
endif()

set_tests_properties(rooms_includes rooms_checker_self_test PROPERTIES
  LABELS cpu
  SKIP_RETURN_CODE 77
  TIMEOUT 60)
