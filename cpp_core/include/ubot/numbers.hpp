// The circle's constants, defined once for the library (M_PI is POSIX, not C++17).
#pragma once

namespace ubot {

constexpr double kPi = 3.14159265358979323846;
constexpr double kTwoPi = 2.0 * kPi;

}  // namespace ubot
