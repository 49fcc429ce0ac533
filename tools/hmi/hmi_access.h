#pragma once
// Who may use cell-hmi: loopback always; anyone else only with the operator's token, which the
// config holds as its SHA-256 and which is compared in constant time. State-changing requests
// also carry the page's CSRF token (a random per-process value the page reads from the same
// origin), so another site cannot make a logged-in browser send them.
#include <string>

namespace cell::hmi {

/// True for the loopback peers (127.0.0.1, ::1, ::ffff:127.0.0.1): the panel PC itself.
bool isLoopbackPeer(const std::string& ip);
/// True when a listen address ("127.0.0.1", "::1", "localhost") is only reachable from loopback.
bool isLoopbackListen(const std::string& address);

/// SHA-256 of `text` as 64 lowercase hex digits.
std::string sha256Hex(const std::string& text);
/// True when `token` hashes to `sha256_hex` (64 hex digits, either case); constant time in the
/// token's content.
bool tokenMatches(const std::string& token, const std::string& sha256_hex);
/// Constant-time equality of two strings of the same length (false when the lengths differ).
bool sameSecret(const std::string& a, const std::string& b);

/// The token carried by an Authorization header: "Bearer TOKEN", or "Basic base64(user:TOKEN)"
/// (the user name is only logged); `user` gets the Basic user name ("" otherwise). Empty when
/// the header is missing or malformed.
std::string credentialOf(const char* authorization, std::string& user);

enum class Access { Allowed, NeedCredential, WrongCredential };
/// The decision for one request from `peer` with this Authorization header.
Access authorize(const std::string& peer, const char* authorization, const std::string& token_sha256, std::string& user);

/// The problem with a listen setting, or "" when fine: "ADDR:PORT" or "[V6]:PORT", and an
/// address beyond loopback only with a credential configured.
std::string listenProblem(const std::string& listen, const std::string& token_sha256);

/// A fresh random secret (hex, from the kernel's random source).
std::string randomSecret(int bytes = 16);

}  // namespace cell::hmi
