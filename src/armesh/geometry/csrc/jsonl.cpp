#include "jsonl.hpp"

#include <charconv>
#include <string_view>

namespace armesh {

void append_python_repr(std::string& out, double x) {
    // to_chars' shortest scientific form gives the digits Python's repr picks (both the
    // shortest string that reads back as x, the nearest one among those)
    char buf[64];
    const auto result = std::to_chars(buf, buf + sizeof buf, x, std::chars_format::scientific);
    const char* p = buf;
    const char* const end = result.ptr;
    if (*p == '-') {
        out += '-';
        ++p;
    }
    char digit_buf[32];  // the mantissa's digits, without the point
    size_t n_digits = 0;
    for (; p != end && *p != 'e'; ++p)
        if (*p != '.') digit_buf[n_digits++] = *p;
    const std::string_view digits(digit_buf, n_digits);
    int exponent = 0;
    const char* e = p + 1;  // past 'e': a sign, then at least two digits
    if (e != end && *e == '+') ++e;
    std::from_chars(e, end, exponent);
    const int point = exponent + 1;  // x = 0.d1d2... * 10^point, as CPython counts it
    const int n = static_cast<int>(digits.size());
    if (point <= -4 || point > 16) {  // CPython's float_repr_style 'short' switch
        out += digits[0];
        if (n > 1) {
            out += '.';
            out.append(digits.substr(1));
        }
        const int e = point - 1;
        out += e < 0 ? "e-" : "e+";
        const int magnitude = e < 0 ? -e : e;
        if (magnitude < 10) out += '0';
        out += std::to_string(magnitude);
    } else if (point <= 0) {
        out += "0.";
        out.append(static_cast<size_t>(-point), '0');
        out += digits;
    } else if (point < n) {
        out.append(digits.substr(0, static_cast<size_t>(point)));
        out += '.';
        out.append(digits.substr(static_cast<size_t>(point)));
    } else {
        out += digits;
        out.append(static_cast<size_t>(point - n), '0');
        out += ".0";
    }
}

std::string jsonl_split_lines(const SplitView& sp) {
    std::string out;
    out.reserve(static_cast<size_t>(sp.n_splits) * 128);
    for (int64_t i = 0; i < sp.n_splits; ++i) {
        out += "{\"vsid\":";
        out += std::to_string(sp.vsid[i]);
        out += sp.midpoint[i] ? ",\"midpoint\":true,\"offset\":[" : ",\"midpoint\":false,\"offset\":[";
        for (int k = 0; k < 3; ++k) {
            if (k) out += ',';
            append_python_repr(out, sp.offset[3 * i + k]);
        }
        out += "],\"topo\":[";
        for (int64_t j = sp.topo_offsets[i]; j < sp.topo_offsets[i + 1]; ++j) {
            if (j > sp.topo_offsets[i]) out += ',';
            out += std::to_string(sp.topo[j]);
        }
        out += "]}\n";
    }
    return out;
}

}  // namespace armesh
