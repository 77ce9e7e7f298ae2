// SPDX-License-Identifier: Apache-2.0
// The test binary's main: GoogleTest's, except that a run in which every selected test was skipped
// (GTEST_SKIP) and none failed exits with 77, which ctest reports as skipped (SKIP_RETURN_CODE,
// tests/gtest_suites.cmake). A run in which any test passed or failed exits as gtest_main's does.
#include <gtest/gtest.h>

int main(int argc, char** argv)
{
    ::testing::InitGoogleTest(&argc, argv);
    const int rc = RUN_ALL_TESTS();
    const ::testing::UnitTest& u = *::testing::UnitTest::GetInstance();
    if (rc == 0 && u.successful_test_count() == 0 && u.skipped_test_count() > 0) return 77;
    return rc;
}
