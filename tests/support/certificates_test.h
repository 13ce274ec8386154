// A test fixture base for the TLS tests (tls_test, http_api_test): a CA, a server and client
// certificate signed by it, and a second CA's client certificate, made by openssl for this run
// with tests/tls/make_certs.sh into a fresh temporary folder once per test suite, and removed
// after it. Made at test time so that no key is ever committed and none expires in the tree.
//
// The script's path is EQUIDIFF_MAKE_CERTS, a compile definition of each test that includes this.
#pragma once

#include <stdlib.h>

#include <cstdlib>
#include <filesystem>
#include <string>

#include "gtest/gtest.h"

#ifndef EQUIDIFF_MAKE_CERTS
#error "EQUIDIFF_MAKE_CERTS (the path of tests/tls/make_certs.sh) must be defined"
#endif

namespace equidiff::testing {

class CertificatesTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    std::string dir = ::testing::TempDir() + "equidiff-certs-XXXXXX";
    ASSERT_NE(mkdtemp(dir.data()), nullptr);
    dir_() = dir;
    const std::string cmd = "sh " EQUIDIFF_MAKE_CERTS " " + dir;
    ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  }
  static void TearDownTestSuite() {
    std::error_code ignored;
    std::filesystem::remove_all(dir_(), ignored);
  }
  // A file the script made: ca.pem, server.pem, server.key, client.pem, ... (see the script).
  static std::string File(const std::string& name) { return dir_() + "/" + name; }

 private:
  static std::string& dir_() {
    static std::string dir;
    return dir;
  }
};

}  // namespace equidiff::testing
