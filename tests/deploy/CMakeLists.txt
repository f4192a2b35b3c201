# Deployment file checks (label deploy): yamllint, the cross-file checker and its self-test, kustomize rendering.
# Debian's python3 first: its python3-yaml is the one scripts/packages.txt installs.
find_program(UNVEIL_DEPLOY_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
find_program(UNVEIL_DEPLOY_PYTHON NAMES python3)
find_program(UNVEIL_YAMLLINT NAMES yamllint)
find_program(UNVEIL_KUBECTL NAMES kubectl)

set(deploy_yaml ${PROJECT_SOURCE_DIR}/docker/compose.yaml ${PROJECT_SOURCE_DIR}/deploy/k8s)
set(checker ${CMAKE_CURRENT_SOURCE_DIR}/check_deploy.py)
set(skip_tool ${CMAKE_CURRENT_SOURCE_DIR}/skip_without.sh)

if(UNVEIL_YAMLLINT)
  add_test(NAME deploy_yamllint
           COMMAND ${UNVEIL_YAMLLINT} --strict -c ${PROJECT_SOURCE_DIR}/.yamllint ${deploy_yaml})
else()
  add_test(NAME deploy_yamllint COMMAND ${skip_tool} yamllint)
endif()

if(UNVEIL_DEPLOY_PYTHON)
  add_test(NAME deploy_manifests COMMAND ${UNVEIL_DEPLOY_PYTHON} ${checker} ${PROJECT_SOURCE_DIR})
  add_test(NAME deploy_checker_self_test
           COMMAND ${UNVEIL_DEPLOY_PYTHON} ${checker} ${PROJECT_SOURCE_DIR} --self-test)
else()
  add_test(NAME deploy_manifests COMMAND ${skip_tool} python3)
  add_test(NAME deploy_checker_self_test COMMAND ${skip_tool} python3)
endif()

# `kubectl kustomize` renders offline; apply/create --dry-run=client still ask an API server, so they are not used.
if(UNVEIL_KUBECTL AND UNVEIL_DEPLOY_PYTHON)
  add_test(NAME deploy_kustomize
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_kustomize.sh ${UNVEIL_KUBECTL} ${UNVEIL_DEPLOY_PYTHON}
                   ${checker} ${PROJECT_SOURCE_DIR} ${UNVEIL_TEST_OUTPUT_DIR}/deploy)
else()
  add_test(NAME deploy_kustomize COMMAND ${skip_tool} kubectl)
endif()

set_tests_properties(deploy_yamllint deploy_manifests deploy_checker_self_test deploy_kustomize PROPERTIES
  LABELS deploy
  SKIP_RETURN_CODE 77
  TIMEOUT 60)
