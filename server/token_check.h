// The bearer token (--token-file), checked by gRPC's server auth filter on a
// call's initial metadata: a call without it is refused UNAUTHENTICATED before
// any of its messages is read, decompressed or parsed. (A unary call's request
// is read and decoded before its handler runs, so a check in the handler comes
// after the work an unauthenticated client should never get.)
#pragma once

#include <memory>
#include <string>
#include <vector>

#include <grpcpp/security/server_credentials.h>

#include "absl/strings/string_view.h"

namespace retarget {

// The status message of a call refused for its token.
inline constexpr char kBearerTokenError[] = "authorization: missing or wrong bearer token";

// The services whose calls need no token by default (--token-exempt): health,
// for probes, and reflection, for grpcurl.
inline constexpr char kDefaultTokenExempt[] =
    "grpc.health.v1.Health,grpc.reflection.v1alpha.ServerReflection";

// Whether `authorization` is "Bearer <token>", in constant time in the
// token's content (only the length may differ in timing).
bool BearerTokenMatches(absl::string_view authorization, absl::string_view token);

// Server credentials, plaintext (both PEMs empty) or TLS (a certificate chain
// and its key), whose calls are refused UNAUTHENTICATED unless they carry
// "authorization: Bearer <token>" or call a service named in `exempt` (full
// names, "grpc.health.v1.Health"). An empty `token` checks nothing.
std::shared_ptr<grpc::ServerCredentials> TokenCheckedCredentials(
    const std::string& cert_pem, const std::string& key_pem, const std::string& token,
    const std::vector<std::string>& exempt);

}  // namespace retarget
