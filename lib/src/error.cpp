#include "lskit/error.h"

#include <utility>

namespace lskit {

SceneError::SceneError(std::string file, std::string pointer, std::string detail)
    : InputError(file + ": " + (pointer.empty() ? std::string("/") : pointer) + ": " + detail)
    , mFile(std::move(file)), mPointer(std::move(pointer)), mDetail(std::move(detail))
{
}

SceneError::SceneError(std::string file, std::size_t line, std::size_t column, std::string detail)
    : InputError(file + ":" + std::to_string(line) + ":" + std::to_string(column) + ": " + detail)
    , mFile(std::move(file)), mDetail(std::move(detail)), mLine(line), mColumn(column)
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
