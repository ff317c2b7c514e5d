#include "jsonl_reader.hpp"

#include <charconv>
#include <cmath>

namespace armesh {

namespace {

bool is_digit(char c) { return c >= '0' && c <= '9'; }

// Reads the text of one line left to right; every step fails on anything unexpected.
struct Cursor {
    const char* p;
    const char* end;

    bool literal(std::string_view s) {
        if (static_cast<size_t>(end - p) < s.size() || std::string_view(p, s.size()) != s)
            return false;
        p += s.size();
        return true;
    }

    // A JSON integer without sign or leading zeros (json rejects "01"; the reference
    // words that), at most 18 digits.
    bool natural(int64_t& value) {
        const char* start = p;
        value = 0;
        while (p != end && is_digit(*p) && p - start < 19) value = 10 * value + (*p++ - '0');
        const auto n = p - start;
        return n > 0 && n <= 18 && !(n > 1 && *start == '0') && (p == end || !is_digit(*p));
    }

    // A JSON number as json.loads then float() make it: from_chars rounds correctly, as
    // Python does; an integer token is a Python int first, so "-0" is +0.0.
    bool number(double& x) {
        const char* start = p;
        if (p != end && *p == '-') ++p;
        const char* int_start = p;
        while (p != end && is_digit(*p)) ++p;
        if (p == int_start || (p - int_start > 1 && *int_start == '0')) return false;
        bool integer = true;
        if (p != end && *p == '.') {
            integer = false;
            const char* frac = ++p;
            while (p != end && is_digit(*p)) ++p;
            if (p == frac) return false;
        }
        if (p != end && (*p == 'e' || *p == 'E')) {
            integer = false;
            ++p;
            if (p != end && (*p == '+' || *p == '-')) ++p;
            const char* exponent = p;
            while (p != end && is_digit(*p)) ++p;
            if (p == exponent) return false;
        }
        const auto [stop, error] = std::from_chars(start, p, x);
        if (error != std::errc() || stop != p || !std::isfinite(x)) return false;
        if (integer && x == 0.0) x = 0.0;
        return true;
    }
};

bool read_line(Cursor c, SplitColumns& out) {
    int64_t vsid;
    if (!c.literal("{\"vsid\":") || !c.natural(vsid) || !c.literal(",\"midpoint\":")) return false;
    uint8_t midpoint;
    if (c.literal("true")) midpoint = 1;
    else if (c.literal("false")) midpoint = 0;
    else return false;
    if (!c.literal(",\"offset\":[")) return false;
    double offset[3];
    for (int k = 0; k < 3; ++k)
        if ((k && !c.literal(",")) || !c.number(offset[k])) return false;
    if (!c.literal("],\"topo\":[")) return false;
    if (!c.literal("]")) {
        do {
            int64_t label;
            if (!c.natural(label) || label > 255) return false;
            out.topo.push_back(static_cast<uint8_t>(label));
        } while (c.literal(","));
        if (!c.literal("]")) return false;
    }
    if (!c.literal("}") || c.p != c.end) return false;
    out.vsid.push_back(vsid);
    out.midpoint.push_back(midpoint);
    out.offset.insert(out.offset.end(), offset, offset + 3);
    out.topo_offsets.push_back(static_cast<int64_t>(out.topo.size()));
    return true;
}

}  // namespace

bool read_split_lines_fast(std::string_view text, SplitColumns& out) {
    out = SplitColumns{};
    size_t i = 0;
    while (i < text.size()) {
        size_t j = text.find('\n', i);
        if (j == std::string_view::npos) j = text.size();
        const std::string_view line = text.substr(i, j - i);
        i = j + 1;
        bool blank = true;
        for (char ch : line) {
            const auto u = static_cast<unsigned char>(ch);
            // other line breaks and whitespace (str.splitlines, str.strip) and non-ASCII:
            // the reference's business
            if (u >= 0x80 || (u < 0x20 && ch != '\t')) return false;
            if (ch != ' ' && ch != '\t') blank = false;
        }
        if (blank) continue;
        if (!read_line({line.data(), line.data() + line.size()}, out)) return false;
    }
    return true;
}

}  // namespace armesh
