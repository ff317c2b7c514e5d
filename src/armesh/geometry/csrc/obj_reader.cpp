#include "obj_reader.hpp"

#include <charconv>

namespace armesh {

namespace {

// The whitespace Python's str.split() splits at, within a line (ASCII).
bool is_blank(char c) { return c == ' ' || c == '\t' || c == '\v' || c == '\f'; }

bool is_digit(char c) { return c >= '0' && c <= '9'; }

// Bytes the reference may read differently: non-ASCII (decoded as UTF-8, with Unicode
// whitespace and digits) and \x1c..\x1f (whitespace to str.split()).
bool refused(char c) {
    const auto u = static_cast<unsigned char>(c);
    return u >= 0x80 || (u >= 0x1c && u <= 0x1f);
}

// A decimal number as Python's float() reads it, in the plain form only: sign, digits,
// an optional fraction and exponent. from_chars rounds correctly, as Python does, so
// the two give the same double.
bool parse_double(const char* begin, const char* end, double& x) {
    const char* p = begin;
    if (p != end && (*p == '+' || *p == '-')) ++p;
    int digits = 0;
    while (p != end && is_digit(*p)) ++p, ++digits;
    if (p != end && *p == '.') {
        ++p;
        while (p != end && is_digit(*p)) ++p, ++digits;
    }
    if (digits == 0) return false;
    if (p != end && (*p == 'e' || *p == 'E')) {
        ++p;
        if (p != end && (*p == '+' || *p == '-')) ++p;
        const char* exponent = p;
        while (p != end && is_digit(*p)) ++p;
        if (p == exponent) return false;
    }
    if (p != end) return false;
    const char* start = *begin == '+' ? begin + 1 : begin;  // from_chars takes no '+'
    const auto [stop, error] = std::from_chars(start, end, x);
    return error == std::errc() && stop == end;  // out of range (1e999): the reference
}

// A face/line/point corner: an integer, then optionally '/' and texture or normal
// indices (ignored, as the reference ignores them). The index as _obj_index makes it
// (1-based, negative: relative), or false when it is malformed or out of range.
bool parse_index(const char* begin, const char* end, int64_t n_vertices, int64_t& index) {
    const char* p = begin;
    const bool negative = p != end && *p == '-';
    if (p != end && (*p == '+' || *p == '-')) ++p;
    int64_t value = 0;
    int digits = 0;
    while (p != end && is_digit(*p)) {
        if (++digits > 18) return false;  // far out of range; the reference says so
        value = 10 * value + (*p++ - '0');
    }
    if (digits == 0 || (p != end && *p != '/')) return false;
    if (negative) value = -value;
    index = value < 0 ? value + n_vertices : value - 1;
    return 0 <= index && index < n_vertices;
}

}  // namespace

bool read_obj_fast(std::string_view text, ObjArrays& out) {
    out = ObjArrays{};
    std::vector<std::string_view> tokens;
    std::vector<int64_t> corners;
    const size_t n = text.size();
    size_t i = 0;
    while (i < n) {
        // one line: up to \n, \r\n or a lone \r (Python's universal newlines)
        size_t j = i;
        tokens.clear();
        bool comment_line = false;
        while (j < n && text[j] != '\n' && text[j] != '\r') {
            if (refused(text[j])) return false;
            if (is_blank(text[j])) {
                ++j;
                continue;
            }
            const size_t start = j;
            if (tokens.empty() && text[j] == '#') comment_line = true;
            while (j < n && text[j] != '\n' && text[j] != '\r' && !is_blank(text[j])) {
                if (refused(text[j])) return false;
                // a '#' later in a line starts a comment for the reference; which line
                // that leaves is its call (whole-line comments are read here)
                if (text[j] == '#' && !comment_line) return false;
                ++j;
            }
            tokens.push_back(text.substr(start, j - start));
        }
        // a backslash ending a line continues it, which can join a skipped line to a
        // read one: the reference's call (a backslash inside a line, as in a Windows
        // path after mtllib, is read here)
        if (j > i && text[j - 1] == '\\') return false;
        i = j + (j + 1 < n && text[j] == '\r' && text[j + 1] == '\n' ? 2 : 1);
        if (tokens.empty() || tokens[0].size() != 1) continue;
        const char kind = tokens[0][0];
        if (kind == 'v') {
            if (tokens.size() < 4) return false;
            for (int k = 1; k <= 3; ++k) {  // further numbers (colours) are not read
                double x;
                if (!parse_double(tokens[k].data(), tokens[k].data() + tokens[k].size(), x))
                    return false;
                out.vertices.push_back(x);
            }
        } else if (kind == 'f' || kind == 'l' || kind == 'p') {
            const auto n_vertices = static_cast<int64_t>(out.vertices.size() / 3);
            corners.clear();
            for (size_t k = 1; k < tokens.size(); ++k) {
                int64_t index;
                if (!parse_index(tokens[k].data(), tokens[k].data() + tokens[k].size(),
                                 n_vertices, index))
                    return false;
                corners.push_back(index);
            }
            if (kind == 'f') {
                if (corners.size() < 3) return false;
                for (size_t k = 1; k + 1 < corners.size(); ++k)
                    out.triangles.insert(out.triangles.end(),
                                         {corners[0], corners[k], corners[k + 1]});
            } else if (kind == 'l') {
                if (corners.size() < 2) return false;
                for (size_t k = 0; k + 1 < corners.size(); ++k)
                    out.edges.insert(out.edges.end(), {corners[k], corners[k + 1]});
            } else {
                for (int64_t c : corners) out.edges.insert(out.edges.end(), {c, c});
            }
        }
    }
    return true;
}

}  // namespace armesh
