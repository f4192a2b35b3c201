# Loader and image codec tests: real files from shared/data, hostile files made by the tests themselves (DICOS
# files with GDCM).
find_package(GDCM REQUIRED)
unveil_add_test(unveil_io_tests
  SOURCES nrrd_test.cpp raw_test.cpp openvdb_test.cpp registry_test.cpp vti_test.cpp metaimage_test.cpp dicom_test.cpp nifti_test.cpp
          confinement_test.cpp sizes_test.cpp allocation_probe.cpp dicos_test.cpp dicos_other_library_test.cpp
          upload_archive_test.cpp
  LIBS unveil_render ZLIB::ZLIB OpenVDB::openvdb gdcmMSFF)
unveil_add_test(unveil_image_tests
  SOURCES image_test.cpp
  LIBS unveil_render ZLIB::ZLIB)
