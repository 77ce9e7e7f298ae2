// SPDX-License-Identifier: Apache-2.0
// The CLI's one parsing layer: list and vector options (see options.h).
#include "options.h"

#include "lskit/error.h"
#include "lskit/edit_distance.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <functional>

namespace lskit::cli {

namespace {

bool isBlank(char c) { return c == ' ' || c == '\t'; }

std::string trimBlanks(const std::string& s)
{
    std::size_t b = 0, e = s.size();
    while (b < e && isBlank(s[b])) ++b;
    while (e > b && isBlank(s[e - 1])) --e;
    return s.substr(b, e - b);
}

std::string inQuotes(const std::string& s) { return "\"" + s + "\""; }

std::string itemLabel(std::size_t index, const std::string& item)
{
    return "item " + std::to_string(index + 1) + " " + inQuotes(item);
}

/// A finite number, the whole item.
double numberItem(const std::string& option, std::size_t index, const std::string& item)
{
    char* end = nullptr;
    const double v = std::strtod(item.c_str(), &end);
    if (item.empty() || end != item.c_str() + item.size() || !std::isfinite(v))
        throw CLI::ValidationError(option, itemLabel(index, item) + " is not a finite number");
    return v;
}

std::string joinWords(const std::vector<std::string>& words)
{
    std::string s;
    for (const auto& w : words) s += (s.empty() ? "" : ", ") + w;
    return s;
}

/// What the words of `option` are, for messages ("unknown grid \"curl\"", as the library said).
std::string nounOf(const std::string& option)
{
    if (option == "--grids") return "grid";
    if (option == "--surfaces") return "test surface";
    if (option == "--operators") return "operator";
    if (option == "--colormap") return "colormap";
    if (option == "--view" || option == "--preview-view") return "view";
    return "value";
}

/// A word that must be one of `allowed`: the CLI::ValidationError names the option and lists them.
std::string checkedWord(const std::string& option, const std::string& word, const std::vector<std::string>& allowed)
{
    if (std::find(allowed.begin(), allowed.end(), word) != allowed.end()) return word;
    std::string best;
    std::size_t bestD = 3;
    for (const auto& a : allowed) {
        const std::size_t d = editDistance(word, a);
        if (d < bestD) {
            bestD = d;
            best = a;
        }
    }
    throw CLI::ValidationError(option, "unknown " + nounOf(option) + " " + inQuotes(word)
                                           + (best.empty() ? std::string() : " (did you mean " + inQuotes(best) + "?)")
                                           + "; expected one of: " + joinWords(allowed));
}

/// Registers `name` as a string option whose value `parse` turns into the typed value (parse
/// throws CLI::ValidationError, reported by CLI11 while the command line is parsed).
CLI::Option* addParsed(CLI::App* sub, const std::string& name, const std::string& description,
                       std::function<void(const std::string& option, const std::string& text)> parse)
{
    const std::string option = name.substr(name.find_last_of(',') + 1);
    return sub->add_option_function<std::string>(
        name, [option, parse](const std::string& text) { parse(option, text); }, description);
}

} // namespace

std::vector<std::string> splitListOption(const std::string& option, const std::string& text)
{
    std::vector<std::string> items;
    std::size_t start = 0;
    for (;;) {
        const std::size_t comma = text.find(',', start);
        const std::string raw = text.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
        const std::string item = trimBlanks(raw);
        if (item.empty())
            throw CLI::ValidationError(option, "item " + std::to_string(items.size() + 1) + " of " + inQuotes(text)
                                                   + " is empty (items are separated by single commas)");
        if (std::find_if(item.begin(), item.end(), isBlank) != item.end())
            throw CLI::ValidationError(option, itemLabel(items.size(), item)
                                                   + " has a blank inside; separate items with commas");
        items.push_back(item);
        if (comma == std::string::npos) break;
        start = comma + 1;
    }
    return items;
}

CLI::Option* addNumberList(CLI::App* sub, const std::string& name, std::vector<double>& out, std::size_t minCount,
                           std::size_t maxCount, const std::string& description)
{
    return addParsed(sub, name, description, [&out, minCount, maxCount](const std::string& option, const std::string& text) {
        const std::vector<std::string> items = splitListOption(option, text);
        if (items.size() < minCount || items.size() > maxCount)
            throw CLI::ValidationError(
                option, inQuotes(text) + " has " + std::to_string(items.size()) + " item(s); expected "
                            + (minCount == maxCount ? std::to_string(minCount)
                                                    : std::to_string(minCount) + " to " + std::to_string(maxCount)));
        std::vector<double> v;
        for (std::size_t i = 0; i < items.size(); ++i) v.push_back(numberItem(option, i, items[i]));
        out = std::move(v);
    });
}

CLI::Option* addWordList(CLI::App* sub, const std::string& name, std::vector<std::string>& out,
                         const std::vector<std::string>& allowed, const std::string& description)
{
    return addParsed(sub, name, description, [&out, allowed](const std::string& option, const std::string& text) {
        std::vector<std::string> v;
        for (const std::string& item : splitListOption(option, text)) {
            const std::string w = allowed.empty() ? item : checkedWord(option, item, allowed);
            if (std::find(v.begin(), v.end(), w) == v.end()) v.push_back(w);
        }
        out = std::move(v);
    });
}

CLI::Option* addOperatorList(CLI::App* sub, const std::string& name, std::vector<Operator>& out,
                             const std::string& description)
{
    return addParsed(sub, name, description, [&out](const std::string& option, const std::string& text) {
        std::vector<std::string> names;
        for (Operator op : allOperators()) names.push_back(operatorName(op));
        std::vector<std::string> allowed = names;
        allowed.push_back("all");
        std::vector<Operator> v;
        for (const std::string& item : splitListOption(option, text)) {
            const std::string w = checkedWord(option, item, allowed);
            if (w == "all") {
                for (Operator op : allOperators())
                    if (std::find(v.begin(), v.end(), op) == v.end()) v.push_back(op);
                continue;
            }
            const Operator op = parseOperator(w);
            if (std::find(v.begin(), v.end(), op) == v.end()) v.push_back(op);
        }
        out = std::move(v);
    });
}

CLI::Option* addCamera(CLI::App* sub, const std::string& name, std::optional<Camera>& out, const std::string& description)
{
    return addParsed(sub, name, description, [&out](const std::string& option, const std::string& text) {
        const std::vector<std::string> items = splitListOption(option, text);
        if (items.size() != 6 && items.size() != 7)
            throw CLI::ValidationError(option, "bad camera " + inQuotes(text) + ": " + std::to_string(items.size())
                                                   + " item(s); expected 6 or 7: "
                                                     "eye_x,eye_y,eye_z,target_x,target_y,target_z[,fov_degrees]");
        double v[7] = {0, 0, 0, 0, 0, 0, 30};
        for (std::size_t i = 0; i < items.size(); ++i) v[i] = numberItem(option, i, items[i]);
        try {
            out = makeCamera(glm::dvec3(v[0], v[1], v[2]), glm::dvec3(v[3], v[4], v[5]), v[6]);
        } catch (const InputError& e) {
            throw CLI::ValidationError(option, std::string(e.what()) + " (" + inQuotes(text) + ")");
        }
    });
}

CLI::Option* addImageSize(CLI::App* sub, const std::string& name, std::array<int, 2>& out,
                          const std::string& description)
{
    return addParsed(sub, name, description, [&out](const std::string& option, const std::string& text) {
        const auto bad = [&](const std::string& why) {
            return CLI::ValidationError(option, "bad size " + inQuotes(text) + ": " + why
                                                    + " (expected WIDTHxHEIGHT, e.g. 800x600, each 1..16384)");
        };
        const auto x = text.find_first_of("xX");
        if (x == std::string::npos) throw bad("no \"x\" between width and height");
        std::array<int, 2> v{};
        const std::string parts[2] = {trimBlanks(text.substr(0, x)), trimBlanks(text.substr(x + 1))};
        for (int k = 0; k < 2; ++k) {
            const std::string& s = parts[k];
            const char* what = k == 0 ? "width" : "height";
            if (s.empty() || s.size() > 6
                || !std::all_of(s.begin(), s.end(), [](char c) { return c >= '0' && c <= '9'; }))
                throw bad(std::string("the ") + what + " " + inQuotes(s) + " is not a whole number");
            v[std::size_t(k)] = std::stoi(s);
            if (v[std::size_t(k)] < 1 || v[std::size_t(k)] > 16384)
                throw bad(std::string("the ") + what + " " + s + " is outside 1..16384");
        }
        out = v;
    });
}

CLI::Option* addRange(CLI::App* sub, const std::string& name, std::optional<std::array<double, 2>>& out,
                      const std::string& description)
{
    return addParsed(sub, name, description, [&out](const std::string& option, const std::string& text) {
        const std::vector<std::string> items = splitListOption(option, text);
        if (items.size() != 2)
            throw CLI::ValidationError(option, "bad range " + inQuotes(text) + ": " + std::to_string(items.size())
                                                   + " item(s); expected LO,HI (e.g. -6,250)");
        const double lo = numberItem(option, 0, items[0]), hi = numberItem(option, 1, items[1]);
        if (!(lo < hi)) throw CLI::ValidationError(option, "bad range " + inQuotes(text) + ": LO must be less than HI");
        out = std::array<double, 2>{lo, hi};
    });
}

CLI::Option* addColormap(CLI::App* sub, const std::string& name, Colormap& out, const std::string& description)
{
    return addParsed(sub, name, description, [&out](const std::string& option, const std::string& text) {
        out = parseColormap(checkedWord(option, trimBlanks(text), {"hsv", "viridis", "coolwarm"}));
    });
}

CLI::Option* addView(CLI::App* sub, const std::string& name, View& out, const std::string& description)
{
    return addParsed(sub, name, description, [&out](const std::string& option, const std::string& text) {
        out = parseView(checkedWord(option, trimBlanks(text), {"iso", "front", "side", "top"}));
    });
}

void requireExtension(const std::string& option, const std::string& path, const std::vector<std::string>& extensions)
{
    std::string lower = path;
    std::transform(lower.begin(), lower.end(), lower.begin(), [](unsigned char c) { return char(std::tolower(c)); });
    for (const std::string& e : extensions)
        if (lower.size() > e.size() && lower.compare(lower.size() - e.size(), e.size(), e) == 0) return;
    throw InputError(option + " " + inQuotes(path) + ": this verb writes " + joinWords(extensions)
                     + " files; give the file one of those extensions");
}

std::string unknownOptionMessage(const CLI::App& verb, const std::vector<std::string>& args)
{
    std::vector<std::string> names;
    for (const CLI::Option* opt : verb.get_options()) {
        for (const std::string& l : opt->get_lnames()) names.push_back("--" + l);
        for (const std::string& s : opt->get_snames()) names.push_back("-" + s);
    }
    for (const std::string& arg : args) {
        if (arg.size() < 2 || arg[0] != '-' || arg == "--") continue;
        if (std::isdigit(static_cast<unsigned char>(arg[1])) || arg[1] == '.') continue; // a negative number
        const std::string name = arg.substr(0, arg.find('='));
        if (std::find(names.begin(), names.end(), name) != names.end()) continue;
        // A cluster of short flags (-qv) is left to CLI11.
        if (name.size() > 2 && name[1] != '-') continue;
        std::string best;
        std::size_t bestD = 4;
        for (const std::string& n : names) {
            const std::size_t d = editDistance(name, n);
            if (d < bestD) {
                bestD = d;
                best = n;
            }
        }
        return "unknown option " + inQuotes(name) + " for 'lskit " + verb.get_name() + "'"
               + (best.empty() ? std::string() : " (did you mean " + inQuotes(best) + "?)") + "; run 'lskit "
               + verb.get_name() + " --help' for the options";
    }
    return "";
}

} // namespace lskit::cli
