#include "server/token_check.h"

#include <cstdlib>
#include <iostream>

#include <grpc/grpc.h>
#include <grpc/grpc_security.h>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"

namespace retarget {
namespace {

struct TokenPolicy {
  std::string token;
  std::vector<std::string> exempt_paths;  // "/grpc.health.v1.Health/"
};

absl::string_view View(const grpc_slice& slice) {
  return {reinterpret_cast<const char*>(GRPC_SLICE_START_PTR(slice)), GRPC_SLICE_LENGTH(slice)};
}

// gRPC's auth metadata processor (grpc_security.h), run by the server auth
// filter once a call's initial metadata is in and before its first message is
// received. Not blocking: it answers at once, on the transport's thread.
void CheckToken(void* state, grpc_auth_context* /*context*/, const grpc_metadata* metadata,
                size_t count, grpc_process_auth_metadata_done_cb done, void* user_data) {
  const auto* policy = static_cast<const TokenPolicy*>(state);
  absl::string_view path;
  absl::string_view authorization;
  int authorizations = 0;
  for (size_t i = 0; i < count; ++i) {
    const absl::string_view key = View(metadata[i].key);
    if (key == ":path") {
      path = View(metadata[i].value);
    } else if (key == "authorization") {
      authorization = View(metadata[i].value);
      ++authorizations;
    }
  }
  // Two tokens are refused: the handler must not read another than this one.
  bool allowed = authorizations == 1 && BearerTokenMatches(authorization, policy->token);
  for (const std::string& exempt : policy->exempt_paths) {
    allowed = allowed || absl::StartsWith(path, exempt);
  }
  done(user_data, nullptr, 0, nullptr, 0, allowed ? GRPC_STATUS_OK : GRPC_STATUS_UNAUTHENTICATED,
       allowed ? nullptr : kBearerTokenError);
}

// grpc::ServerCredentials over core credentials that carry CheckToken. gRPC
// 1.51's InsecureServerCredentials() takes no processor (it asserts), while the
// core's plaintext credentials do, so both kinds are made here from the core.
class CoreServerCredentials final : public grpc::ServerCredentials {
 public:
  explicit CoreServerCredentials(grpc_server_credentials* credentials)
      : credentials_(credentials) {}
  ~CoreServerCredentials() override { grpc_server_credentials_release(credentials_); }

  void SetAuthMetadataProcessor(const std::shared_ptr<grpc::AuthMetadataProcessor>&) override {
    // The token's processor is set when these are made; a second would replace it.
    std::cerr << "retarget-server: TokenCheckedCredentials take no other processor" << std::endl;
    std::abort();
  }

 private:
  int AddPortToServer(const std::string& address, grpc_server* server) override {
    return grpc_server_add_http2_port(server, address.c_str(), credentials_);
  }

  grpc_server_credentials* credentials_;
};

}  // namespace

bool BearerTokenMatches(absl::string_view authorization, absl::string_view token) {
  constexpr absl::string_view kBearer = "Bearer ";
  if (authorization.size() != kBearer.size() + token.size()) return false;
  if (authorization.substr(0, kBearer.size()) != kBearer) return false;
  authorization.remove_prefix(kBearer.size());
  unsigned char diff = 0;
  for (size_t i = 0; i < token.size(); ++i) {
    diff |= static_cast<unsigned char>(authorization[i] ^ token[i]);
  }
  return diff == 0;
}

std::shared_ptr<grpc::ServerCredentials> TokenCheckedCredentials(
    const std::string& cert_pem, const std::string& key_pem, const std::string& token,
    const std::vector<std::string>& exempt) {
  grpc_server_credentials* core = nullptr;
  if (cert_pem.empty()) {
    core = grpc_insecure_server_credentials_create();
  } else {
    grpc_ssl_pem_key_cert_pair pair = {key_pem.c_str(), cert_pem.c_str()};
    core = grpc_ssl_server_credentials_create_ex(nullptr, &pair, 1,
                                                 GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE, nullptr);
  }
  if (!token.empty()) {
    auto* policy = new TokenPolicy{token, {}};
    for (const std::string& service : exempt) {
      policy->exempt_paths.push_back(absl::StrCat("/", service, "/"));
    }
    grpc_auth_metadata_processor processor;
    processor.process = CheckToken;
    processor.destroy = [](void* state) { delete static_cast<TokenPolicy*>(state); };
    processor.state = policy;
    grpc_server_credentials_set_auth_metadata_processor(core, processor);
  }
  return std::make_shared<CoreServerCredentials>(core);
}

}  // namespace retarget
