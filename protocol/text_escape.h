// Untrusted bytes (file names, header values, loader messages) as printable text for log lines and messages.
#pragma once

#include <optional>
#include <string>
#include <string_view>

namespace unveil::protocol {

// The bytes with everything that is not printable UTF-8 escaped: \n, \r, \t; other control characters (C0, DEL,
// C1) and bytes that are not valid UTF-8 as \xNN; line and paragraph separators and bidirectional overrides
// (which reorder what a reader sees) as \u{NNNN}; and the backslash itself doubled, so that two different byte
// strings never escape to the same text.
std::string escapeBytes(std::string_view bytes);

// escapeBytes in double quotes, with the quote escaped too: how a log line names a file or a value it was given.
std::string quoteBytes(std::string_view bytes);

// What the log formatters apply to every whole message: the same escapes as escapeBytes but the backslash kept
// as it is (the names a message quotes are escaped already), so that no message can end its line, start a
// forged one, or hold bytes that are not UTF-8, whatever a caller passed in.
std::string escapeLogText(std::string_view text);

// Why the bytes cannot be shown or stored as they are ("holds a control character", "is not valid UTF-8"), or
// nullopt for printable UTF-8 (which may still hold the characters escapeBytes writes as \u{NNNN}: those are
// refused too).
std::optional<std::string> unprintableReason(std::string_view bytes);

}  // namespace unveil::protocol
