// SPDX-License-Identifier: Apache-2.0
#include "lskit/scene.h"
#include "lskit/edit_distance.h"

#include "lskit/point_file.h"

#include "lskit/error.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <initializer_list>
#include <map>
#include <memory>
#include <set>
#include <sstream>
#include <vector>

#include <sys/stat.h>

namespace lskit {

namespace {

using nlohmann::json;

/// RFC 6901 escaping of one reference token.
std::string escapeToken(const std::string& s)
{
    std::string out;
    for (char c : s) {
        if (c == '~') out += "~0";
        else if (c == '/') out += "~1";
        else out += c;
    }
    return out;
}

std::string child(const std::string& ptr, const std::string& key) { return ptr + "/" + escapeToken(key); }
std::string child(const std::string& ptr, std::size_t i) { return ptr + "/" + std::to_string(i); }

const char* typeName(const json& j)
{
    switch (j.type()) {
    case json::value_t::null: return "null";
    case json::value_t::boolean: return "a boolean";
    case json::value_t::string: return "a string";
    case json::value_t::array: return "an array";
    case json::value_t::object: return "an object";
    case json::value_t::number_integer:
    case json::value_t::number_unsigned:
    case json::value_t::number_float: return "a number";
    default: return "an unsupported value";
    }
}

std::string show(double v)
{
    std::ostringstream s;
    s.precision(12);
    s << v;
    return s.str();
}

std::string suggestion(const std::string& word, const std::vector<std::string>& options)
{
    std::string best;
    std::size_t bestD = 3;
    for (const auto& o : options) {
        const std::size_t d = editDistance(word, o);
        if (d < bestD) { bestD = d; best = o; }
    }
    return best.empty() ? std::string() : " (did you mean \"" + best + "\"?)";
}

std::string joinQuoted(const std::vector<std::string>& v)
{
    std::string s;
    for (std::size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + ("\"" + v[i] + "\"");
    return s;
}

/// 1-based line and column of byte offset `pos` in `text`.
void lineColumn(const std::string& text, std::size_t pos, std::size_t& line, std::size_t& col)
{
    line = 1;
    col = 1;
    pos = std::min(pos, text.size());
    for (std::size_t i = 0; i < pos; ++i) {
        if (text[i] == '\n') { ++line; col = 1; }
        else ++col;
    }
}

/// nlohmann's message without its "[json.exception.…] " tag and "parse error at line L, column C: "
/// prefix (the location is reported by lskit itself).
std::string cleanMessage(std::string msg)
{
    if (msg.rfind("[json.exception", 0) == 0) {
        const auto close = msg.find("] ");
        if (close != std::string::npos) msg = msg.substr(close + 2);
    }
    if (msg.rfind("parse error", 0) == 0) {
        const auto colon = msg.find(": ");
        if (colon != std::string::npos) msg = msg.substr(colon + 2);
    }
    return msg;
}

/// Syntax checking pass: reports line:column of syntax errors, rejects documents nested far too
/// deep and notices duplicate keys.
class StrictSax : public nlohmann::json_sax<json> {
public:
    StrictSax(std::string file, const std::string& text) : mFile(std::move(file)), mText(text) {}

    bool null() override { return value(); }
    bool boolean(bool) override { return value(); }
    bool number_integer(number_integer_t) override { return value(); }
    bool number_unsigned(number_unsigned_t) override { return value(); }
    bool number_float(number_float_t, const string_t&) override { return value(); }
    bool string(string_t&) override { return value(); }
    bool binary(binary_t&) override { return value(); }
    bool start_object(std::size_t) override
    {
        value();
        checkDepth();
        mStack.push_back({true, 0, {}, pointer()});
        mPath.emplace_back();
        return true;
    }
    bool key(string_t& k) override
    {
        // A duplicate is reported with every other error of the file, at its position
        // (PositionScanner); here it is only noticed.
        if (!mStack.back().keys.insert(k).second) duplicates = true;
        mPath.back() = "/" + escapeToken(k);
        return true;
    }
    /// True when some object has a key twice (nlohmann's DOM parser silently keeps the last one).
    bool duplicates = false;
    bool end_object() override { return pop(); }
    bool start_array(std::size_t) override
    {
        value();
        checkDepth();
        mStack.push_back({false, 0, {}, pointer()});
        mPath.emplace_back();
        return true;
    }
    bool end_array() override { return pop(); }
    bool parse_error(std::size_t position, const std::string& lastToken, const nlohmann::detail::exception& ex) override
    {
        // `position` counts the characters read: the error is at the last one read, except that an
        // unexpected string is reported where it starts (its opening quote), not at its end.
        std::size_t at = position ? position - 1 : 0;
        const bool stringToken = lastToken.size() >= 2 && lastToken.front() == '"' && lastToken.back() == '"'
                                 && lastToken.find('\n') == std::string::npos;
        if (stringToken && position >= lastToken.size()) at = position - lastToken.size();
        std::size_t line, column;
        lineColumn(mText, at, line, column);
        // nlohmann's message looks like "[json.exception.parse_error.101] parse error at line 3,
        // column 5: syntax error while parsing ..."; keep the part after the location.
        throw SceneError(mFile, line, column, cleanMessage(ex.what()));
    }

private:
    struct Frame {
        bool object;
        std::size_t index;
        std::set<std::string> keys;
        std::string pointer;
    };
    /// Scenes nest two JSON levels per CSG level (node object, children array); reject far deeper
    /// documents here, before the DOM parser spends time and memory on them.
    void checkDepth() const
    {
        if (mStack.size() > std::size_t(2 * kMaxSceneDepth + 8))
            throw SceneError(mFile, pointer(), "nesting is deeper than the limit of " + std::to_string(kMaxSceneDepth)
                                                   + " shape levels");
    }
    std::string pointer() const
    {
        std::string p;
        for (const auto& s : mPath) p += s;
        return p;
    }
    bool value()
    {
        if (!mStack.empty() && !mStack.back().object)
            mPath.back() = "/" + std::to_string(mStack.back().index++);
        return true;
    }
    bool pop()
    {
        mStack.pop_back();
        mPath.pop_back();
        return true;
    }
    std::string mFile;
    std::vector<Frame> mStack;
    std::vector<std::string> mPath;
    const std::string& mText;
};

/// Error positions (issue 12): where every value of a syntactically valid JSON text starts, by
/// JSON pointer: the byte offset of a member's key (object members), of the value (array
/// elements, the root). Also finds duplicate keys, each at the position of its second occurrence.
/// Run only when the file has an error (a large valid scene pays nothing).
class PositionScanner {
public:
    struct Duplicate {
        std::string objectPointer, key;
        std::size_t offset;
    };

    explicit PositionScanner(const std::string& text) : mText(text) {}

    void run()
    {
        skipWs();
        if (mI < mText.size()) {
            positions[""] = mI;
            value("");
        }
    }

    std::map<std::string, std::size_t> positions;
    std::vector<Duplicate> duplicates;

private:
    bool more() const { return mI < mText.size(); }
    void skipWs()
    {
        while (more() && (mText[mI] == ' ' || mText[mI] == '\t' || mText[mI] == '\n' || mText[mI] == '\r')) ++mI;
    }
    static void appendUtf8(std::string& out, unsigned long cp)
    {
        if (cp < 0x80) out += char(cp);
        else if (cp < 0x800) { out += char(0xC0 | (cp >> 6)); out += char(0x80 | (cp & 0x3F)); }
        else if (cp < 0x10000) {
            out += char(0xE0 | (cp >> 12)); out += char(0x80 | ((cp >> 6) & 0x3F)); out += char(0x80 | (cp & 0x3F));
        } else {
            out += char(0xF0 | (cp >> 18)); out += char(0x80 | ((cp >> 12) & 0x3F));
            out += char(0x80 | ((cp >> 6) & 0x3F)); out += char(0x80 | (cp & 0x3F));
        }
    }
    unsigned long hex4()
    {
        unsigned long v = 0;
        for (int k = 0; k < 4 && more(); ++k, ++mI) {
            const char c = mText[mI];
            v = v * 16 + unsigned(c >= 'a' ? c - 'a' + 10 : c >= 'A' ? c - 'A' + 10 : c - '0');
        }
        return v;
    }
    /// A string token (at its opening quote), decoded as nlohmann decodes keys.
    std::string str()
    {
        std::string r;
        ++mI;
        while (more() && mText[mI] != '"') {
            if (mText[mI] != '\\') {
                r += mText[mI++];
                continue;
            }
            ++mI;
            if (!more()) break;
            const char c = mText[mI++];
            switch (c) {
            case 'b': r += '\b'; break;
            case 'f': r += '\f'; break;
            case 'n': r += '\n'; break;
            case 'r': r += '\r'; break;
            case 't': r += '\t'; break;
            case 'u': {
                unsigned long cp = hex4();
                if (cp >= 0xD800 && cp < 0xDC00 && mI + 1 < mText.size() && mText[mI] == '\\' && mText[mI + 1] == 'u') {
                    mI += 2;
                    const unsigned long lo = hex4();
                    cp = 0x10000 + ((cp - 0xD800) << 10) + (lo - 0xDC00);
                }
                appendUtf8(r, cp);
                break;
            }
            default: r += c; break; // \" \\ \/
            }
        }
        ++mI; // closing quote
        return r;
    }
    void value(const std::string& ptr)
    {
        skipWs();
        if (!more()) return;
        const char c = mText[mI];
        if (c == '{') {
            ++mI;
            std::set<std::string> keys;
            for (;;) {
                skipWs();
                if (!more() || mText[mI] == '}') break;
                if (mText[mI] == ',') { ++mI; continue; }
                const std::size_t at = mI;
                const std::string k = str();
                const std::string p = child(ptr, k);
                if (!keys.insert(k).second) duplicates.push_back({ptr, k, at});
                else positions.emplace(p, at);
                skipWs();
                if (more() && mText[mI] == ':') ++mI;
                value(p);
            }
            if (more()) ++mI;
        } else if (c == '[') {
            ++mI;
            std::size_t n = 0;
            for (;;) {
                skipWs();
                if (!more() || mText[mI] == ']') break;
                if (mText[mI] == ',') { ++mI; continue; }
                const std::string p = child(ptr, n++);
                positions.emplace(p, mI);
                value(p);
            }
            if (more()) ++mI;
        } else if (c == '"') {
            str();
        } else {
            while (more() && std::strchr(",]} \t\r\n", mText[mI]) == nullptr) ++mI;
        }
    }

    const std::string& mText;
    std::size_t mI = 0;
};

/// Unwinds the Parser to the nearest point where it can go on with the rest of the file (the
/// next child of a CSG node, the next top-level key); the error itself is already recorded.
struct NodeFailed {};

/// Most copies one mirror / repeat / radial_repeat node may make (each is a compiled child).
constexpr long long kMaxPatternCopies = 1000000;

/// Most errors one scene file reports (the rest are counted).
constexpr std::size_t kMaxSceneErrors = 20;

class Parser {
public:
    Parser(std::string file, const std::string& text, const MeshReader& readMesh)
        : mFile(std::move(file)), mText(text), mReadMesh(readMesh)
    {
    }

    /// The position pass, run on first use.
    const PositionScanner& scanner() const
    {
        if (!mScanner) {
            mScanner = std::make_unique<PositionScanner>(mText);
            mScanner->run();
        }
        return *mScanner;
    }

    /// The scene's voxel size, needed by mesh nodes (their sampled distance field).
    double voxelSize = 0.01;

    /// Records an error at `ptr` (with the line:column where that value starts) and goes on.
    void report(const std::string& ptr, const std::string& msg) const { reportAt(ptr, position(ptr), msg); }
    void reportAt(const std::string& ptr, std::size_t offset, const std::string& msg) const
    {
        ++mTotal;
        SceneIssue i;
        i.pointer = ptr;
        i.detail = msg;
        if (offset != std::string::npos) lineColumn(mText, offset, i.line, i.column);
        mIssues.push_back({offset, std::move(i)});
    }
    /// Records an error at `ptr` and abandons the current node (NodeFailed, caught where the parser
    /// can go on with the rest of the file).
    [[noreturn]] void fail(const std::string& ptr, const std::string& msg) const
    {
        report(ptr, msg);
        throw NodeFailed{};
    }
    /// Runs `f`; an error inside it is recorded and the parser goes on after it. False on error.
    template<class F>
    bool attempt(F&& f) const
    {
        try {
            f();
            return true;
        } catch (const NodeFailed&) {
            return false;
        }
    }
    bool failed() const { return !mIssues.empty(); }
    /// Every recorded error in file order, as one SceneError (at most kMaxSceneErrors listed).
    [[noreturn]] void throwAll() const
    {
        std::vector<std::pair<std::size_t, SceneIssue>> sorted = mIssues;
        std::stable_sort(sorted.begin(), sorted.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
        std::vector<SceneIssue> issues;
        for (std::size_t k = 0; k < sorted.size() && k < kMaxSceneErrors; ++k) issues.push_back(sorted[k].second);
        throw SceneError(mFile, std::move(issues), mTotal);
    }
    /// Byte offset where the value at `ptr` (or its nearest ancestor in the text) starts.
    std::size_t position(std::string ptr) const
    {
        const std::map<std::string, std::size_t>& positions = scanner().positions;
        for (;;) {
            auto it = positions.find(ptr);
            if (it != positions.end()) return it->second;
            if (ptr.empty()) return std::string::npos;
            ptr = ptr.substr(0, ptr.find_last_of('/'));
        }
    }
    /// The "type" of the node at `ptr` as written in the file ("" when unknown).
    std::string typeAt(const std::string& ptr) const
    {
        auto it = mTypes.find(ptr);
        return it == mTypes.end() ? std::string() : it->second;
    }

    /// Records every unknown key of `j`; then, when there was one and `abandon` is set, abandons
    /// the node (its other checks would mostly repeat the typo: a "missing" key spelt wrong).
    void allowKeys(const json& j, const std::string& ptr, const std::vector<std::string>& keys,
                   bool abandon = true) const
    {
        bool unknown = false;
        for (auto it = j.begin(); it != j.end(); ++it) {
            if (std::find(keys.begin(), keys.end(), it.key()) == keys.end()) {
                unknown = true;
                report(child(ptr, it.key()), "unknown key \"" + it.key() + "\"" + suggestion(it.key(), keys)
                                                 + "; allowed here: " + joinQuoted(keys));
            }
        }
        if (unknown && abandon) throw NodeFailed{};
    }
    /// A non-zero normal, normalised (scaled by its largest component first, so that the length
    /// neither overflows nor underflows).
    glm::dvec3 unitNormal(const json& j, const std::string& ptr) const
    {
        const glm::dvec3 n = vec3(j, ptr);
        const double m = std::max({std::abs(n.x), std::abs(n.y), std::abs(n.z)});
        if (!(m > 0)) fail(ptr, "must be non-zero");
        const glm::dvec3 u = n / m;
        return u / glm::length(u);
    }

    const json& require(const json& j, const std::string& ptr, const std::string& key) const
    {
        auto it = j.find(key);
        if (it == j.end()) fail(ptr, "missing required key \"" + key + "\"");
        return *it;
    }

    double number(const json& j, const std::string& ptr) const
    {
        if (!j.is_number()) fail(ptr, std::string("must be a number, got ") + typeName(j));
        const double v = j.get<double>();
        if (!std::isfinite(v)) fail(ptr, "must be a finite number");
        return v;
    }
    double positive(const json& j, const std::string& ptr) const
    {
        const double v = number(j, ptr);
        if (!(v > 0)) fail(ptr, "must be > 0, got " + show(v));
        return v;
    }
    double numberOr(const json& obj, const std::string& ptr, const std::string& key, double dflt) const
    {
        auto it = obj.find(key);
        return it == obj.end() ? dflt : number(*it, child(ptr, key));
    }
    glm::dvec3 vec3(const json& j, const std::string& ptr) const
    {
        if (!j.is_array() || j.size() != 3)
            fail(ptr, std::string("must be an array of 3 numbers, got ") + describe(j));
        return {number(j[0], child(ptr, 0)), number(j[1], child(ptr, 1)), number(j[2], child(ptr, 2))};
    }
    glm::dvec3 vec3Or(const json& obj, const std::string& ptr, const std::string& key, glm::dvec3 dflt) const
    {
        auto it = obj.find(key);
        return it == obj.end() ? dflt : vec3(*it, child(ptr, key));
    }
    glm::dvec3 positiveVec(const json& j, const std::string& ptr, std::size_t n) const
    {
        if (!j.is_array() || j.size() != n)
            fail(ptr, "must be an array of " + std::to_string(n) + " numbers > 0, got " + describe(j));
        glm::dvec3 v(0.0);
        for (std::size_t i = 0; i < n; ++i) v[int(i)] = positive(j[i], child(ptr, i));
        return v;
    }
    /// A 4×4 matrix given as 4 rows (row-major) → GLM's column-major m[col][row].
    glm::dmat4 matrix4(const json& j, const std::string& ptr) const
    {
        if (!j.is_array() || j.size() != 4) fail(ptr, "must be an array of 4 rows of 4 numbers, got " + describe(j));
        glm::dmat4 m(0.0);
        for (std::size_t r = 0; r < 4; ++r) {
            const std::string rp = child(ptr, r);
            if (!j[r].is_array() || j[r].size() != 4) fail(rp, "must be a row of 4 numbers, got " + describe(j[r]));
            for (std::size_t c = 0; c < 4; ++c) m[int(c)][int(r)] = number(j[r][c], child(rp, c));
        }
        return m;
    }
    std::string describe(const json& j) const
    {
        if (j.is_array()) return "an array of " + std::to_string(j.size());
        return typeName(j);
    }

    Affine transform(const json& j, const std::string& ptr) const
    {
        if (!j.is_object()) fail(ptr, std::string("must be an object, got ") + typeName(j));
        if (j.contains("matrix")) {
            for (const char* k : {"translate", "rotate", "scale"})
                if (j.contains(k))
                    fail(child(ptr, k), std::string("\"") + k
                                            + "\" cannot be combined with \"matrix\": use one form or the other");
            allowKeys(j, ptr, {"matrix"});
            const std::string mp = child(ptr, "matrix");
            const glm::dmat4 m = matrix4(j["matrix"], mp);
            try {
                return Affine::fromMatrix(m);
            } catch (const InvalidShape& e) {
                fail(mp, e.what());
            }
        }
        allowKeys(j, ptr, {"translate", "rotate", "scale"});
        const glm::dvec3 t = vec3Or(j, ptr, "translate", glm::dvec3(0.0));
        const glm::dvec3 r = vec3Or(j, ptr, "rotate", glm::dvec3(0.0));
        glm::dvec3 s(1.0);
        if (auto it = j.find("scale"); it != j.end()) {
            const std::string sp = child(ptr, "scale");
            if (it->is_number()) {
                const double v = number(*it, sp);
                if (!(v > 0)) fail(sp, "must be > 0, got " + show(v) + " (use the \"matrix\" form for reflections)");
                s = glm::dvec3(v);
            } else {
                if (!it->is_array() || it->size() != 3)
                    fail(sp, "must be a number or an array of 3 numbers, got " + describe(*it));
                s = vec3(*it, sp);
                for (int i = 0; i < 3; ++i)
                    if (!(s[i] > 0))
                        fail(child(sp, std::size_t(i)),
                             "must be > 0, got " + show(s[i]) + " (use the \"matrix\" form for reflections)");
            }
        }
        try {
            return Affine::fromTRS(t, r, s);
        } catch (const InvalidShape& e) {
            fail(ptr, e.what());
        }
    }

    Shape node(const json& j, const std::string& ptr, const Affine& parent, int depth) const
    {
        if (depth > kMaxSceneDepth)
            fail(ptr, "nesting is deeper than the limit of " + std::to_string(kMaxSceneDepth) + " levels");
        if (!j.is_object()) fail(ptr, std::string("a shape node must be an object, got ") + typeName(j));
        const json& typeJ = require(j, ptr, "type");
        if (!typeJ.is_string()) fail(child(ptr, "type"), std::string("must be a string, got ") + typeName(typeJ));
        const std::string type = typeJ.get<std::string>();
        mTypes[ptr] = type;

        Affine toWorld = parent;
        if (auto it = j.find("transform"); it != j.end()) {
            const Affine local = transform(*it, child(ptr, "transform"));
            try {
                toWorld = parent * local;
            } catch (const InvalidShape& e) {
                fail(child(ptr, "transform"), std::string("combined with the enclosing transforms: ") + e.what());
            }
        }

        static const std::vector<std::string> kTypes = {
            "sphere", "box", "torus", "cylinder", "capsule", "cone", "halfspace",
            "quadric", "plane", "elliptic_cylinder", "ellipsoid", "elliptic_cone",
            "elliptic_paraboloid", "hyperbolic_paraboloid", "hyperboloid", "mesh", "spheres",
            "union", "intersection", "difference", "offset", "shell", "open", "close", "smooth",
            "mirror", "repeat", "radial_repeat", "extrude", "revolve", "twist", "bend", "taper", "elongate"};
        if (type == "union" || type == "intersection" || type == "difference")
            return csg(j, ptr, type, toWorld, depth);
        if (type == "mirror" || type == "repeat" || type == "radial_repeat")
            return pattern(j, ptr, type, toWorld, depth);
        if (type == "offset" || type == "shell" || type == "open" || type == "close" || type == "smooth")
            return levelSetOp(j, ptr, type, toWorld, depth);
        if (type == "twist" || type == "bend" || type == "taper" || type == "elongate")
            return warp(j, ptr, type, toWorld, depth);

        auto keys = [&](std::initializer_list<std::string> own) {
            std::vector<std::string> k{"type", "transform"};
            k.insert(k.end(), own);
            allowKeys(j, ptr, k);
        };
        auto param = [&](const std::string& key) { return child(ptr, key); };

        Shape out;
        out.pointer = ptr;
        try {
            if (type == "sphere") {
                keys({"radius", "center"});
                out.node = PlacedPrimitive{Sphere(positive(require(j, ptr, "radius"), param("radius")),
                                                  vec3Or(j, ptr, "center", glm::dvec3(0.0))), toWorld};
            } else if (type == "box") {
                keys({"size", "center", "rounding"});
                const glm::dvec3 size = positiveVec(require(j, ptr, "size"), param("size"), 3);
                const double rounding = numberOr(j, ptr, "rounding", 0.0);
                if (rounding < 0) fail(param("rounding"), "must be >= 0, got " + show(rounding));
                const double maxRounding = 0.5 * std::min({size.x, size.y, size.z});
                if (rounding > maxRounding)
                    fail(param("rounding"), "must be between 0 and half the smallest size (" + show(maxRounding)
                                                + "), got " + show(rounding));
                out.node = PlacedPrimitive{Box(size, vec3Or(j, ptr, "center", glm::dvec3(0.0)), rounding), toWorld};
            } else if (type == "torus") {
                keys({"major_radius", "minor_radius"});
                out.node = PlacedPrimitive{Torus(positive(require(j, ptr, "major_radius"), param("major_radius")),
                                                 positive(require(j, ptr, "minor_radius"), param("minor_radius"))),
                                           toWorld};
            } else if (type == "cylinder") {
                keys({"radius", "height"});
                out.node = PlacedPrimitive{Cylinder(positive(require(j, ptr, "radius"), param("radius")),
                                                    positive(require(j, ptr, "height"), param("height"))),
                                           toWorld};
            } else if (type == "capsule") {
                keys({"a", "b", "radius"});
                out.node = PlacedPrimitive{Capsule(vec3(require(j, ptr, "a"), param("a")),
                                                   vec3(require(j, ptr, "b"), param("b")),
                                                   positive(require(j, ptr, "radius"), param("radius"))),
                                           toWorld};
            } else if (type == "cone") {
                keys({"radius", "height"});
                out.node = PlacedPrimitive{Cone(positive(require(j, ptr, "radius"), param("radius")),
                                                positive(require(j, ptr, "height"), param("height"))),
                                           toWorld};
            } else if (type == "halfspace") {
                keys({"normal", "offset"});
                // docs/scene-format.md: the normal is normalised first and the offset is a
                // length (world units of the node's frame): the boundary passes through −offset·n̂.
                const glm::dvec3 n = unitNormal(require(j, ptr, "normal"), param("normal"));
                const HalfSpace local(n, numberOr(j, ptr, "offset", 0.0));
                // A half-space stays a half-space under any affine map: fold the map in exactly.
                // local: n·x + o < 0 with x = L⁻¹w + t  ⇒  (L⁻ᵀn)·w + (n·t + o) < 0.
                const glm::dmat4& inv = toWorld.inverse();
                const glm::dvec3 wn = glm::transpose(glm::dmat3(inv)) * local.normal;
                const double wo = glm::dot(local.normal, glm::dvec3(inv[3])) + local.offset;
                out.node = PlacedPrimitive{HalfSpace(wn, wo), Affine()};
            } else if (type == "mesh") {
                keys({"file", "unsigned"});
                out.node = PlacedPrimitive{mesh(j, ptr, toWorld), Affine()};
            } else if (type == "spheres") {
                keys({"file", "centers", "radius", "radii"});
                out.node = PlacedPrimitive{spheres(j, ptr), toWorld};
            } else if (type == "extrude") {
                keys({"height", "profile"});
                const double h = positive(require(j, ptr, "height"), param("height"));
                Profile pr = profile(require(j, ptr, "profile"), param("profile"), depth + 1);
                out.node = PlacedPrimitive{Extrusion(std::move(pr), h), toWorld};
            } else if (type == "revolve") {
                keys({"offset", "profile"});
                const double o = numberOr(j, ptr, "offset", 0.0);
                Profile pr = profile(require(j, ptr, "profile"), param("profile"), depth + 1);
                try {
                    out.node = PlacedPrimitive{Revolution(std::move(pr), o), toWorld};
                } catch (const InvalidShape& e) {
                    fail(param("profile"), std::string("revolve: ") + e.what());
                }
            } else if (std::find(kTypes.begin(), kTypes.end(), type) != kTypes.end()) {
                out.node = PlacedPrimitive{quadric(j, ptr, type, toWorld, keys), Affine()};
            } else {
                fail(child(ptr, "type"), "unknown shape type \"" + type + "\"" + suggestion(type, kTypes)
                                             + "; known types: " + joinQuoted(kTypes));
            }
        } catch (const InvalidShape& e) {
            fail(ptr, std::string(type) + ": " + e.what());
        }
        return out;
    }

    /// A pattern node (issue 16): mirror, repeat or radial_repeat of its one `child`, compiled to
    /// the sharp union of the child compiled once per copy with the copy's map composed into its
    /// placement — the very Shape the copies written out as separate nodes (each with the copy's
    /// "matrix", "translate" or "rotate" transform) compile to, so the build gives the same bits.
    /// Copies of a leaf are leaves of one union: the one-pass union rasterizes them together.
    Shape pattern(const json& j, const std::string& ptr, const std::string& type, const Affine& toWorld,
                  int depth) const
    {
        std::vector<Affine> copies;
        if (type == "mirror") {
            allowKeys(j, ptr, {"type", "transform", "axes", "child"});
            const json& a = require(j, ptr, "axes");
            static const std::vector<std::string> kAxes = {"x", "y", "z", "xy", "xz", "yz", "xyz"};
            if (!a.is_string()) fail(child(ptr, "axes"), std::string("must be a string, got ") + typeName(a));
            const std::string axes = a.get<std::string>();
            if (std::find(kAxes.begin(), kAxes.end(), axes) == kAxes.end())
                fail(child(ptr, "axes"), "unknown axes \"" + axes + "\"" + suggestion(axes, kAxes) +
                                             "; known: " + joinQuoted(kAxes));
            // Every combination of reflections through the named planes (2, 4 or 8 copies).
            std::vector<int> named;
            for (char c : axes) named.push_back(c - 'x');
            for (unsigned m = 0; m < (1u << named.size()); ++m) {
                glm::dmat4 r(1.0);
                for (std::size_t k = 0; k < named.size(); ++k)
                    if (m & (1u << k)) r[named[k]][named[k]] = -1.0;
                copies.push_back(Affine::fromMatrix(r));
            }
        } else if (type == "repeat") {
            allowKeys(j, ptr, {"type", "transform", "spacing", "count", "child"});
            const glm::dvec3 sp = positiveVec(require(j, ptr, "spacing"), child(ptr, "spacing"), 3);
            const json& cj = require(j, ptr, "count");
            const std::string cp = child(ptr, "count");
            if (!cj.is_array() || cj.size() != 3)
                fail(cp, "must be an array of 3 integers >= 1, got " + describe(cj));
            long long n[3];
            for (std::size_t a = 0; a < 3; ++a) {
                const json& v = cj[a];
                if (!v.is_number_integer() || v.get<long long>() < 1 || v.get<long long>() > kMaxPatternCopies)
                    fail(child(cp, a), "must be an integer from 1 to " + std::to_string(kMaxPatternCopies) + ", got " +
                                           v.dump());
                n[a] = v.get<long long>();
            }
            if (n[0] * n[1] > kMaxPatternCopies || n[0] * n[1] * n[2] > kMaxPatternCopies)
                fail(cp, "at most " + std::to_string(kMaxPatternCopies) + " copies, got " +
                             std::to_string(n[0]) + " x " + std::to_string(n[1]) + " x " + std::to_string(n[2]));
            for (long long k = 0; k < n[2]; ++k)
                for (long long jy = 0; jy < n[1]; ++jy)
                    for (long long i = 0; i < n[0]; ++i) {
                        const glm::dvec3 t((double(i) - 0.5 * double(n[0] - 1)) * sp.x,
                                           (double(jy) - 0.5 * double(n[1] - 1)) * sp.y,
                                           (double(k) - 0.5 * double(n[2] - 1)) * sp.z);
                        copies.push_back(Affine::fromTRS(t, glm::dvec3(0.0), glm::dvec3(1.0)));
                    }
        } else {
            allowKeys(j, ptr, {"type", "transform", "count", "child"});
            const json& cj = require(j, ptr, "count");
            if (!cj.is_number_integer() || cj.get<long long>() < 1 || cj.get<long long>() > kMaxPatternCopies)
                fail(child(ptr, "count"),
                     "must be an integer from 1 to " + std::to_string(kMaxPatternCopies) + ", got " + cj.dump());
            const long long n = cj.get<long long>();
            for (long long k = 0; k < n; ++k)
                copies.push_back(Affine::fromTRS(glm::dvec3(0.0), glm::dvec3(0.0, 0.0, 360.0 * double(k) / double(n)),
                                                 glm::dvec3(1.0)));
        }
        const json& c = require(j, ptr, "child");
        const std::string cp = child(ptr, "child");
        // Nested patterns multiply: bound the copies of the whole nest, not only of this node.
        const double outer = mPatternCopies;
        if (outer * double(copies.size()) > double(kMaxPatternCopies))
            fail(ptr, "nested patterns would make " + show(outer * double(copies.size())) + " copies, more than " +
                          std::to_string(kMaxPatternCopies));
        struct Restore {
            double& v;
            double old;
            ~Restore() { v = old; }
        } restore{mPatternCopies, outer};
        mPatternCopies = outer * double(copies.size());
        // The first copy reports the child's errors; the others would repeat them.
        Shape first = node(c, cp, toWorld * copies.front(), depth + 1);
        if (copies.size() == 1) return first;
        Shape out;
        out.pointer = ptr;
        out.node = CsgOp::Union;
        out.children.reserve(copies.size());
        out.children.push_back(std::move(first));
        for (std::size_t k = 1; k < copies.size(); ++k) out.children.push_back(node(c, cp, toWorld * copies[k], depth + 1));
        return out;
    }

    /// A 2-D profile node (profile.h): circle, rectangle, ellipse, polygon, or 2-D union,
    /// intersection, difference of `children` with `blend`, each with an optional 2-D
    /// `transform` {"translate": [x, y], "rotate": degrees, "scale": s > 0}.
    Profile profile(const json& j, const std::string& ptr, int depth) const
    {
        if (depth > kMaxSceneDepth)
            fail(ptr, "nesting is deeper than the limit of " + std::to_string(kMaxSceneDepth) + " levels");
        if (!j.is_object()) fail(ptr, std::string("a profile node must be an object, got ") + typeName(j));
        const json& typeJ = require(j, ptr, "type");
        if (!typeJ.is_string()) fail(child(ptr, "type"), std::string("must be a string, got ") + typeName(typeJ));
        const std::string type = typeJ.get<std::string>();
        static const std::vector<std::string> kProfileTypes = {"circle", "rectangle", "ellipse", "polygon",
                                                               "union", "intersection", "difference"};
        auto keys = [&](std::initializer_list<std::string> own) {
            std::vector<std::string> k{"type", "transform"};
            k.insert(k.end(), own);
            allowKeys(j, ptr, k);
        };
        auto param = [&](const std::string& key) { return child(ptr, key); };
        auto center = [&]() {
            auto it = j.find("center");
            return it == j.end() ? glm::dvec2(0.0) : vec2(*it, param("center"));
        };
        Profile out;
        try {
            if (type == "circle") {
                keys({"radius", "center"});
                out = Profile::circle(positive(require(j, ptr, "radius"), param("radius")), center());
            } else if (type == "rectangle") {
                keys({"size", "center", "rounding"});
                const glm::dvec3 size = positiveVec(require(j, ptr, "size"), param("size"), 2);
                const double rounding = numberOr(j, ptr, "rounding", 0.0);
                const double maxRounding = 0.5 * std::min(size.x, size.y);
                if (rounding < 0 || rounding > maxRounding)
                    fail(param("rounding"), "must be between 0 and half the smaller size (" + show(maxRounding) +
                                                "), got " + show(rounding));
                out = Profile::rectangle(glm::dvec2(size), center(), rounding);
            } else if (type == "ellipse") {
                keys({"radii", "center"});
                const glm::dvec3 r = positiveVec(require(j, ptr, "radii"), param("radii"), 2);
                out = Profile::ellipse(glm::dvec2(r), center());
            } else if (type == "polygon") {
                keys({"points"});
                const json& pj = require(j, ptr, "points");
                const std::string pp = param("points");
                if (!pj.is_array()) fail(pp, "must be an array of [x, y] points, got " + describe(pj));
                if (pj.size() < 3) fail(pp, "a polygon needs at least 3 points, got " + std::to_string(pj.size()));
                std::vector<glm::dvec2> pts;
                for (std::size_t i = 0; i < pj.size(); ++i) pts.push_back(vec2(pj[i], child(pp, i)));
                try {
                    out = Profile::polygon(std::move(pts));
                } catch (const InvalidShape& e) {
                    fail(pp, e.what());
                }
            } else if (type == "union" || type == "intersection" || type == "difference") {
                keys({"children", "blend"});
                const double k = numberOr(j, ptr, "blend", 0.0);
                if (k < 0) fail(param("blend"), "must be >= 0, got " + show(k));
                const json& kids = require(j, ptr, "children");
                const std::string cp = param("children");
                if (!kids.is_array()) fail(cp, std::string("must be an array of profile nodes, got ") + typeName(kids));
                if (kids.size() < 2) fail(cp, type + " needs at least 2 children, got " + std::to_string(kids.size()));
                std::vector<Profile> cs;
                bool ok = true;
                for (std::size_t i = 0; i < kids.size(); ++i)
                    ok &= attempt([&] { cs.push_back(profile(kids[i], child(cp, i), depth + 1)); });
                if (!ok) throw NodeFailed{};
                out = Profile::combined(type == "union"          ? Profile::Kind::Union
                                        : type == "intersection" ? Profile::Kind::Intersection
                                                                 : Profile::Kind::Difference,
                                        std::move(cs), k);
            } else {
                fail(child(ptr, "type"), "unknown profile type \"" + type + "\"" + suggestion(type, kProfileTypes) +
                                             "; known profile types: " + joinQuoted(kProfileTypes));
            }
        } catch (const InvalidShape& e) {
            fail(ptr, type + ": " + e.what());
        }
        if (auto it = j.find("transform"); it != j.end()) {
            const std::string tp = param("transform");
            if (!it->is_object()) fail(tp, std::string("must be an object, got ") + typeName(*it));
            allowKeys(*it, tp, {"translate", "rotate", "scale"});
            Similarity2 t;
            if (auto tt = it->find("translate"); tt != it->end()) t.translate = vec2(*tt, child(tp, "translate"));
            t.rotateDegrees = numberOr(*it, tp, "rotate", 0.0);
            if (auto ts = it->find("scale"); ts != it->end()) {
                if (!ts->is_number())
                    fail(child(tp, "scale"), std::string("must be a number > 0 (profiles take a uniform scale), got ") +
                                                 typeName(*ts));
                t.scale = positive(*ts, child(tp, "scale"));
            }
            out = out.placed(t);
        }
        return out;
    }
    glm::dvec2 vec2(const json& j, const std::string& ptr) const
    {
        if (!j.is_array() || j.size() != 2) fail(ptr, std::string("must be an array of 2 numbers, got ") + describe(j));
        return {number(j[0], child(ptr, 0)), number(j[1], child(ptr, 1))};
    }

    /// A mesh node: the file (relative to the scene file's directory) read and placed in world
    /// space. Read errors keep the mesh file's own location (line or byte) and gain the node's
    /// pointer.
    MeshSolid mesh(const json& j, const std::string& ptr, const Affine& toWorld) const
    {
        const json& fileJ = require(j, ptr, "file");
        if (!fileJ.is_string() || fileJ.get<std::string>().empty())
            fail(child(ptr, "file"), std::string("must be a non-empty string (a .obj, .ply or .stl path), got ") +
                                         typeName(fileJ));
        bool unsignedField = false;
        if (auto it = j.find("unsigned"); it != j.end()) {
            if (!it->is_boolean()) fail(child(ptr, "unsigned"), std::string("must be true or false, got ") + typeName(*it));
            unsignedField = it->get<bool>();
        }
        std::string path = fileJ.get<std::string>();
        if (path.front() != '/') {
            const auto slash = mFile.find_last_of('/');
            if (slash != std::string::npos) path = mFile.substr(0, slash + 1) + path;
        }
        if (!mReadMesh)
            fail(child(ptr, "file"), "cannot read the mesh file " + path
                                         + ": no mesh reader was given to the scene parser (pass lskit::readMesh from "
                                           "lskit/mesh_io.h, library lskit::io)");
        Mesh m;
        try {
            m = mReadMesh(path);
        } catch (const Error& e) {
            fail(child(ptr, "file"), std::string("cannot use the mesh: ") + e.what());
        }
        for (auto& p : m.points) {
            const glm::dvec3 w = toWorld.apply(glm::dvec3(p[0], p[1], p[2]));
            p = glm::vec3(float(w.x), float(w.y), float(w.z));
        }
        if (glm::determinant(glm::dmat3(toWorld.matrix())) < 0) {
            // A mirror turns the faces inside out; rewind them so they stay outward.
            for (auto& t : m.triangles) std::swap(t[1], t[2]);
            for (auto& q : m.quads) std::swap(q[1], q[3]);
        }
        m.normals.clear();
        return MeshSolid(m, unsignedField, voxelSize, path);
    }

    /// A spheres node: inline "centers" or a point "file" (relative to the scene file's
    /// directory), with "radius" for every sphere or per-sphere "radii" (inline) or radii from the
    /// file (overriding "radius"). Point file errors keep the file's own line or byte offset.
    SphereSet spheres(const json& j, const std::string& ptr) const
    {
        const bool hasFile = j.contains("file"), hasCenters = j.contains("centers");
        if (hasFile == hasCenters)
            fail(ptr, hasFile ? "\"file\" and \"centers\" cannot be combined: use one or the other"
                              : "missing required key \"file\" (a point file) or \"centers\" (inline points)");
        if (j.contains("radius") && j.contains("radii"))
            fail(child(ptr, "radii"), "\"radius\" and \"radii\" cannot be combined: use one or the other");
        std::optional<double> radius;
        if (auto it = j.find("radius"); it != j.end()) radius = positive(*it, child(ptr, "radius"));
        std::vector<Sphere> out;
        if (hasCenters) {
            const json& cj = j["centers"];
            const std::string cp = child(ptr, "centers");
            if (!cj.is_array() || cj.empty())
                fail(cp, "must be a non-empty array of [x, y, z] points, got " + describe(cj));
            const json* rj = j.contains("radii") ? &j["radii"] : nullptr;
            const std::string rp = child(ptr, "radii");
            if (rj && (!rj->is_array() || rj->size() != cj.size()))
                fail(rp, "must be an array of " + std::to_string(cj.size()) + " numbers > 0 (one per center), got " +
                             describe(*rj));
            if (!rj && !radius) fail(ptr, "missing required key \"radius\" (or \"radii\", one per center)");
            out.reserve(cj.size());
            for (std::size_t i = 0; i < cj.size(); ++i) {
                const glm::dvec3 c = vec3(cj[i], child(cp, i));
                const double r = rj ? positive((*rj)[i], child(rp, i)) : *radius;
                out.emplace_back(r, c);
            }
            return SphereSet(std::move(out), "inline");
        }
        if (j.contains("radii"))
            fail(child(ptr, "radii"), "\"radii\" is for inline \"centers\"; a point file gives per-point radii "
                                      "as a 4th column or a PLY 'radius'/'pscale' property");
        const json& fileJ = j["file"];
        if (!fileJ.is_string() || fileJ.get<std::string>().empty())
            fail(child(ptr, "file"),
                 std::string("must be a non-empty string (a .ply, .xyz or .csv path), got ") + typeName(fileJ));
        std::string path = fileJ.get<std::string>();
        if (path.front() != '/') {
            const auto slash = mFile.find_last_of('/');
            if (slash != std::string::npos) path = mFile.substr(0, slash + 1) + path;
        }
        PointSet pts;
        try {
            pts = readPointFile(path);
        } catch (const Error& e) {
            fail(child(ptr, "file"), std::string("cannot use the point file: ") + e.what());
        }
        if (pts.radii.empty() && !radius)
            fail(ptr, "missing required key \"radius\": " + path +
                          " has no per-point radii (a 4th column, or a PLY 'radius' or 'pscale' property)");
        out.reserve(pts.positions.size());
        for (std::size_t i = 0; i < pts.positions.size(); ++i)
            out.emplace_back(pts.radii.empty() ? *radius : pts.radii[i], pts.positions[i]);
        return SphereSet(std::move(out), path);
    }

    template<class Keys>
    Quadric quadric(const json& j, const std::string& ptr, const std::string& type, const Affine& toWorld,
                    Keys&& keys) const
    {
        auto param = [&](const std::string& key) { return child(ptr, key); };
        Quadric q = [&]() -> Quadric {
            if (type == "quadric") {
                keys({"Q"});
                const std::string qp = param("Q");
                const glm::dmat4 m = matrix4(require(j, ptr, "Q"), qp);
                try {
                    return Quadric::fromMatrix(m);
                } catch (const InvalidShape& e) {
                    fail(qp, e.what());
                }
            }
            if (type == "plane") {
                keys({"normal", "offset"});
                // Normalised first, like halfspace: the offset is a length, not offset / |normal|.
                const glm::dvec3 n = unitNormal(require(j, ptr, "normal"), param("normal"));
                return Quadric::plane(n, numberOr(j, ptr, "offset", 0.0));
            }
            if (type == "hyperboloid") {
                keys({"radii", "sheets"});
                const glm::dvec3 r = positiveVec(require(j, ptr, "radii"), param("radii"), 3);
                int sheets = 1;
                if (auto it = j.find("sheets"); it != j.end()) {
                    if (!it->is_number_integer() || (it->get<long long>() != 1 && it->get<long long>() != 2))
                        fail(param("sheets"), "must be 1 or 2, got " + it->dump());
                    sheets = int(it->get<long long>());
                }
                return Quadric::hyperboloid(r.x, r.y, r.z, sheets);
            }
            keys({"radii"});
            const bool three = type == "ellipsoid" || type == "elliptic_cone";
            const glm::dvec3 r = positiveVec(require(j, ptr, "radii"), param("radii"), three ? 3 : 2);
            if (type == "elliptic_cylinder") return Quadric::ellipticCylinder(r.x, r.y);
            if (type == "ellipsoid") return Quadric::ellipsoid(r.x, r.y, r.z);
            if (type == "elliptic_cone") return Quadric::ellipticCone(r.x, r.y, r.z);
            if (type == "elliptic_paraboloid") return Quadric::ellipticParaboloid(r.x, r.y);
            return Quadric::hyperbolicParaboloid(r.x, r.y);
        }();
        if (!toWorld.isIdentity()) q = q.transformed(toWorld.matrix());
        return q;
    }

    Shape csg(const json& j, const std::string& ptr, const std::string& type, const Affine& toWorld, int depth) const
    {
        allowKeys(j, ptr, {"type", "transform", "children", "blend"});
        Shape out;
        out.pointer = ptr;
        out.node = type == "union" ? CsgOp::Union : type == "intersection" ? CsgOp::Intersection : CsgOp::Difference;
        const double k = numberOr(j, ptr, "blend", 0.0);
        if (k < 0) fail(child(ptr, "blend"), "must be >= 0, got " + show(k));
        // The blend radius is a world length: it scales with the node's transform.
        out.blend = k * toWorld.scale();
        const json& kids = require(j, ptr, "children");
        const std::string cp = child(ptr, "children");
        if (!kids.is_array()) fail(cp, std::string("must be an array of shape nodes, got ") + typeName(kids));
        if (kids.size() < 2)
            fail(cp, type + " needs at least 2 children, got " + std::to_string(kids.size()));
        // A bad child is recorded and its siblings are still checked (every error in one run).
        // (Reserved: a Shape is large, and a union of 10,000 children moved every element about
        // once more as the vector grew.)
        out.children.reserve(kids.size());
        for (std::size_t i = 0; i < kids.size(); ++i)
            attempt([&] { out.children.push_back(node(kids[i], child(cp, i), toWorld, depth + 1)); });
        return out;
    }

    /// A level-set operation node (offset, shell, open, close, smooth) over its one `child`.
    /// Lengths are world lengths: they scale with the node's transform, like blend radii.
    Shape levelSetOp(const json& j, const std::string& ptr, const std::string& type, const Affine& toWorld,
                     int depth) const
    {
        LevelSetOp op;
        const double scale = toWorld.scale();
        auto length = [&](const std::string& key) { return number(require(j, ptr, key), child(ptr, key)); };
        auto count = [&](const std::string& key, int dflt) {
            auto it = j.find(key);
            if (it == j.end()) return dflt;
            if (!it->is_number_integer() || it->get<long long>() < 1 || it->get<long long>() > 1000)
                fail(child(ptr, key), "must be an integer from 1 to 1000, got " + it->dump());
            return int(it->get<long long>());
        };
        if (type == "offset") {
            allowKeys(j, ptr, {"type", "transform", "distance", "child"});
            op.kind = LevelSetOp::Kind::Offset;
            op.amount = length("distance") * scale;
        } else if (type == "shell") {
            allowKeys(j, ptr, {"type", "transform", "thickness", "child"});
            op.kind = LevelSetOp::Kind::Shell;
            const double t = length("thickness");
            if (!(t > 0)) fail(child(ptr, "thickness"), "must be > 0, got " + show(t));
            op.amount = t * scale;
        } else if (type == "open" || type == "close") {
            allowKeys(j, ptr, {"type", "transform", "radius", "child"});
            op.kind = type == "open" ? LevelSetOp::Kind::Open : LevelSetOp::Kind::Close;
            const double r = length("radius");
            if (r < 0) fail(child(ptr, "radius"), "must be >= 0, got " + show(r));
            op.amount = r * scale;
        } else {
            allowKeys(j, ptr, {"type", "transform", "filter", "iterations", "width", "child"});
            op.kind = LevelSetOp::Kind::Smooth;
            const json& f = require(j, ptr, "filter");
            if (!f.is_string()) fail(child(ptr, "filter"), std::string("must be a string, got ") + typeName(f));
            try {
                op.filter = parseSmoothFilter(f.get<std::string>());
            } catch (const InputError& e) {
                fail(child(ptr, "filter"), e.what());
            }
            op.iterations = count("iterations", 1);
            op.width = count("width", 1);
        }
        const json& c = require(j, ptr, "child");
        Shape out;
        out.pointer = ptr;
        out.node = op;
        out.children.push_back(node(c, child(ptr, "child"), toWorld, depth + 1));
        return out;
    }

    /// A warp node (warp.h): twist, bend, taper or elongate of its one `child`, which is compiled
    /// in the warp's own frame (its leaves placed relative to it); the node keeps the frame.
    Shape warp(const json& j, const std::string& ptr, const std::string& type, const Affine& toWorld, int depth) const
    {
        Warp::Kind kind = Warp::Kind::Twist;
        double amount = 0;
        glm::dvec3 length(0.0);
        std::string key; // the parameter's key
        if (type == "twist") {
            allowKeys(j, ptr, {"type", "transform", "angle", "child"});
            key = "angle";
            amount = number(require(j, ptr, key), child(ptr, key));
        } else if (type == "bend") {
            allowKeys(j, ptr, {"type", "transform", "radius", "child"});
            kind = Warp::Kind::Bend;
            key = "radius";
            amount = positive(require(j, ptr, key), child(ptr, key));
        } else if (type == "taper") {
            allowKeys(j, ptr, {"type", "transform", "rate", "child"});
            kind = Warp::Kind::Taper;
            key = "rate";
            amount = number(require(j, ptr, key), child(ptr, key));
        } else {
            allowKeys(j, ptr, {"type", "transform", "length", "child"});
            kind = Warp::Kind::Elongate;
            key = "length";
            const json& l = require(j, ptr, key);
            const std::string lp = child(ptr, key);
            if (!l.is_array() || l.size() != 3) fail(lp, "must be an array of 3 numbers >= 0, got " + describe(l));
            for (std::size_t a = 0; a < 3; ++a) {
                length[int(a)] = number(l[a], child(lp, a));
                if (length[int(a)] < 0) fail(child(lp, a), "must be >= 0, got " + show(length[int(a)]));
            }
        }
        const json& c = require(j, ptr, "child");
        Shape out;
        out.pointer = ptr;
        out.children.push_back(node(c, child(ptr, "child"), Affine(), depth + 1));
        const Shape& kid = out.children.front();
        try {
            Warp w = Warp::make(kind, amount, length, toWorld, kid.bounds());
            if (kind == Warp::Kind::Elongate && kid.isLeaf() && kid.leaf().exact()) {
                // A sphere centred at the origin elongates to a capsule or rounded box: exact.
                if (const auto* sp = std::get_if<Sphere>(&kid.leaf().primitive)) {
                    const glm::dvec3 centre = kid.leaf().toWorld.apply(sp->center);
                    w.exact = glm::length(centre) <= 1e-12 * sp->radius * kid.leaf().toWorld.scale();
                }
            }
            out.node = w;
        } catch (const InvalidShape& e) {
            fail(ptr, e.what());
        }
        return out;
    }

    std::string mFile;
    const std::string& mText;
    const MeshReader& mReadMesh;
    mutable std::unique_ptr<PositionScanner> mScanner;
    mutable std::vector<std::pair<std::size_t, SceneIssue>> mIssues; ///< with byte offsets, for sorting
    mutable std::size_t mTotal = 0;
    mutable std::map<std::string, std::string> mTypes;
    /// Copies made by the enclosing pattern nodes of the node being compiled (their product).
    mutable double mPatternCopies = 1;
};

/// First leaf (depth-first) whose bounds are infinite.
const Shape* firstUnbounded(const Shape& s)
{
    if (s.isLeaf()) {
        const Bounds b = s.leaf().bounds();
        return b.isEmpty() || b.isFinite() ? nullptr : &s;
    }
    for (const Shape& c : s.children)
        if (const Shape* u = firstUnbounded(c)) return u;
    return nullptr;
}

} // namespace

Scene parseScene(const std::string& text, const std::string& file, const MeshReader& readMesh)
{
    if (text.find_first_not_of(" \t\r\n") == std::string::npos)
        throw SceneError(file, 1, 1, "the file is empty; expected a JSON object");
    bool duplicates = false;
    {
        StrictSax sax(file, text);
        json::sax_parse(text, &sax);
        duplicates = sax.duplicates;
    }
    json doc;
    try {
        doc = json::parse(text);
    } catch (const json::parse_error& e) {
        std::size_t line, col;
        lineColumn(text, e.byte ? e.byte - 1 : 0, line, col);
        throw SceneError(file, line, col, cleanMessage(e.what()));
    } catch (const json::exception& e) {
        throw SceneError(file, "", cleanMessage(e.what()));
    }

    // Every error of the file is recorded (Parser::fail, report) and thrown together at the end.
    Parser p(file, text, readMesh);
    if (duplicates)
        for (const auto& d : p.scanner().duplicates)
            p.reportAt(d.objectPointer, d.offset, "duplicate key \"" + d.key + "\"");
    if (!doc.is_object()) {
        p.report("", std::string("a scene must be a JSON object, got ") + typeName(doc));
        p.throwAll();
    }
    p.allowKeys(doc, "", {"$schema", "lskit", "voxel_size", "half_width", "name", "domain", "shape"}, false);

    Scene scene;
    scene.fileName = file;
    scene.text = text;
    // A wrong version stops here: the rest may be a format this lskit does not know.
    if (!p.attempt([&] {
            const json& ver = p.require(doc, "", "lskit");
            if (!ver.is_number_integer() || ver.get<long long>() != 1)
                p.fail("/lskit", "unsupported format version " + ver.dump() + "; this lskit reads version 1");
        }))
        p.throwAll();
    p.attempt([&] { scene.voxelSize = p.positive(p.require(doc, "", "voxel_size"), "/voxel_size"); });
    p.attempt([&] {
        scene.halfWidth = p.numberOr(doc, "", "half_width", 3.0);
        if (!(scene.halfWidth >= 1)) p.fail("/half_width", "must be >= 1 (voxels), got " + show(scene.halfWidth));
    });
    p.attempt([&] {
        if (auto it = doc.find("name"); it != doc.end()) {
            if (!it->is_string() || it->get<std::string>().empty())
                p.fail("/name", it->is_string() ? std::string("must not be empty")
                                                 : std::string("must be a non-empty string, got ") + typeName(*it));
            scene.name = it->get<std::string>();
        }
    });
    p.attempt([&] {
        if (auto it = doc.find("domain"); it != doc.end()) {
            if (!it->is_object())
                p.fail("/domain", std::string("must be an object {\"min\", \"max\"}, got ") + typeName(*it));
            p.allowKeys(*it, "/domain", {"min", "max"});
            Bounds d;
            const bool okMin = p.attempt([&] { d.min = p.vec3(p.require(*it, "/domain", "min"), "/domain/min"); });
            const bool okMax = p.attempt([&] { d.max = p.vec3(p.require(*it, "/domain", "max"), "/domain/max"); });
            if (!okMin || !okMax) return;
            for (int a = 0; a < 3; ++a)
                if (!(d.min[a] < d.max[a]))
                    p.fail("/domain", "empty domain: min[" + std::to_string(a) + "] = " + show(d.min[a])
                                          + " is not less than max[" + std::to_string(a) + "] = " + show(d.max[a]));
            scene.domain = d;
        }
    });
    p.voxelSize = scene.voxelSize;
    p.attempt([&] { scene.shape = p.node(p.require(doc, "", "shape"), "/shape", Affine(), 0); });
    if (p.failed()) p.throwAll();

    const Bounds sb = scene.shape.bounds();
    if (!scene.domain && !sb.isEmpty() && !sb.isFinite()) {
        const Shape* u = firstUnbounded(scene.shape);
        const std::string type = u ? p.typeAt(u->pointer) : std::string();
        p.report(u ? u->pointer : "/shape",
                 std::string("the shape is unbounded (") + (!type.empty() ? type : u ? u->leaf().typeName() : "shape")
                     + "): the scene needs a \"domain\" {\"min\": [x,y,z], \"max\": [x,y,z]}");
        p.throwAll();
    }
    return scene;
}

Scene loadScene(const std::string& path, const MeshReader& readMesh)
{
    struct stat st {};
    if (::stat(path.c_str(), &st) == 0 && S_ISDIR(st.st_mode))
        throw InputFileError(path, "is a directory, not a scene file");
    std::ifstream in(path, std::ios::binary);
    if (!in) throw InputFileError(path, std::string("cannot open the scene file for reading: ") + std::strerror(errno));
    std::ostringstream ss;
    ss << in.rdbuf();
    if (in.bad()) throw InputFileError(path, "read error");
    return parseScene(ss.str(), path, readMesh);
}

} // namespace lskit
