// SPDX-License-Identifier: Apache-2.0
#include "lskit/error.h"

#include <algorithm>
#include <utility>

namespace lskit {

namespace {

std::string issueLine(const std::string& file, const SceneIssue& i)
{
    std::string s = file;
    if (i.line) s += ":" + std::to_string(i.line) + ":" + std::to_string(i.column);
    s += ": ";
    if (i.semantic) s += (i.pointer.empty() ? std::string("/") : i.pointer) + ": ";
    return s + i.detail;
}

std::string issueLines(const std::string& file, const std::vector<SceneIssue>& issues, std::size_t total)
{
    std::string s;
    for (const SceneIssue& i : issues) s += (s.empty() ? "" : "\n") + issueLine(file, i);
    if (total > issues.size())
        s += "\n" + file + ": " + std::to_string(total - issues.size()) + " more error(s) not shown ("
             + std::to_string(total) + " in all)";
    return s;
}

SceneIssue firstOf(const std::vector<SceneIssue>& issues)
{
    return issues.empty() ? SceneIssue{} : issues.front();
}

} // namespace

SceneError::SceneError(std::string file, std::string pointer, std::string detail)
    : InputError(file + ": " + (pointer.empty() ? std::string("/") : pointer) + ": " + detail)
    , mFile(std::move(file)), mPointer(std::move(pointer)), mDetail(std::move(detail))
    , mIssues{SceneIssue{true, mPointer, 0, 0, mDetail}}
{
}

SceneError::SceneError(std::string file, std::size_t line, std::size_t column, std::string detail)
    : InputError(file + ":" + std::to_string(line) + ":" + std::to_string(column) + ": " + detail)
    , mFile(std::move(file)), mDetail(std::move(detail)), mLine(line), mColumn(column)
    , mIssues{SceneIssue{false, "", line, column, mDetail}}
{
}

SceneError::SceneError(std::string file, std::vector<SceneIssue> issues, std::size_t total)
    : InputError(issueLines(file, issues, std::max(total, issues.size())))
    , mFile(std::move(file)), mPointer(firstOf(issues).pointer), mDetail(firstOf(issues).detail)
    , mLine(firstOf(issues).line), mColumn(firstOf(issues).column), mIssues(std::move(issues))
    , mTotal(std::max(total, mIssues.size()))
{
}

IoError::IoError(std::string path, const std::string& detail)
    : Error(path + ": " + detail), mPath(std::move(path))
{
}

BadFileError::BadFileError(std::string path, const std::string& detail)
    : InputError(path + ": " + detail), mPath(std::move(path))
{
}

} // namespace lskit
