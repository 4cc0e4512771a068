# GoogleTest suites, one executable per area; every TEST is its own ctest entry.
marl_add_all_subdirectories()

# Every `Suite.Name` that README.md, docs/ or a folder README cites names a test that exists.
add_test(NAME Docs.CitedTestsExist COMMAND python3 ${PROJECT_SOURCE_DIR}/scripts/check_doc_tests.py)
set_tests_properties(Docs.CitedTestsExist PROPERTIES LABELS unit)
