// vmpp examples — CLI11 checks for numeric options that refuse NaN and infinities. CLI11's own
// PositiveNumber and NonNegativeNumber compare with `<`, which NaN passes, so `--downsample nan`
// used to run an odometry on empty scans; and their messages print the range as 0 to 1.79e308 in
// full. These give "--downsample: nan is not a finite number > 0".
#pragma once

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <string>

#include <CLI/CLI.hpp>

namespace vmpp_examples {
namespace detail {

/// A CLI11 check of one option value: a finite number > 0 (`positive`) or >= 0.
inline CLI::Validator finiteNumber(bool positive) {
  const std::string what = positive ? "a finite number > 0" : "a finite number >= 0";
  return CLI::Validator(
      [positive, what](std::string& text) -> std::string {
        const char* begin = text.c_str();
        char* end = nullptr;
        errno = 0;
        const double v = std::strtod(begin, &end);
        if (end == begin || *end != '\0' || errno == ERANGE || !std::isfinite(v) || v < 0 || (positive && v == 0))
          return text + " is not " + what;
        return std::string();
      },
      positive ? "POSITIVE" : "NONNEGATIVE");
}

}  // namespace detail

/// Finite and > 0 (for integer options too: the text is checked before it is converted).
inline const CLI::Validator kPositiveFinite = detail::finiteNumber(true);
/// Finite and >= 0.
inline const CLI::Validator kNonNegativeFinite = detail::finiteNumber(false);

}  // namespace vmpp_examples
