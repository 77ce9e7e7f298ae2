// SPDX-License-Identifier: Apache-2.0
#include "lskit/output_set.h"

#include "lskit/atomic_file.h"
#include "lskit/error.h"

#include <cerrno>
#include <cstdlib>
#include <cstring>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

namespace lskit {

namespace {

/// A new empty file named like `path` with a hidden prefix and `tag`, in the same directory.
std::string uniqueBeside(const std::string& path, const std::string& tag, const std::string& requested)
{
    const auto slash = path.find_last_of('/');
    const std::string base = slash == std::string::npos ? path : path.substr(slash + 1);
    const std::string dir = slash == std::string::npos ? std::string() : path.substr(0, slash + 1);
    std::string tmpl = dir + "." + base + tag + "-XXXXXX";
    std::vector<char> buf(tmpl.begin(), tmpl.end());
    buf.push_back('\0');
    const int fd = ::mkstemp(buf.data());
    if (fd < 0)
        throw IoError(requested, std::string("cannot create a file in '") + directoryOf(path) + "': " + std::strerror(errno));
    ::close(fd);
    return buf.data();
}

} // namespace

OutputSet::~OutputSet()
{
    if (!mCommitted) removeStaging();
}

void OutputSet::removeStaging()
{
    for (Entry& e : mEntries) {
        if (e.staging.empty()) continue;
        ::unlink(e.staging.c_str());
        if (onStaging) onStaging(e.staging, false);
        e.staging.clear();
    }
}

void OutputSet::add(const std::string& requested)
{
    const std::string target = resolveOutputTarget(requested);
    for (const Entry& e : mEntries) {
        struct stat a {}, b {};
        const bool same = e.target == target
                          || (::stat(e.target.c_str(), &a) == 0 && ::stat(target.c_str(), &b) == 0
                              && a.st_dev == b.st_dev && a.st_ino == b.st_ino);
        if (same)
            throw InputError(requested + ": the same file is given for two outputs (" + e.requested + " and "
                             + requested + ")");
    }
    Entry e;
    e.requested = requested;
    e.target = target;
    e.staging = uniqueBeside(target, ".lskit-stage", requested);
    mEntries.push_back(e);
    if (onStaging) onStaging(e.staging, true);
}

OutputSet::Entry& OutputSet::find(const std::string& path)
{
    for (Entry& e : mEntries)
        if (e.requested == path) return e;
    throw Error("OutputSet: " + path + " was not added before it was written");
}

void OutputSet::write(const std::string& path, const std::function<void(const std::string&)>& writer)
{
    Entry& e = find(path);
    try {
        writer(e.staging);
    } catch (const InputFileError&) {
        throw;
    } catch (const IoError& err) {
        if (err.path() != e.staging) throw;
        // "<staging>: detail" → "<path>: detail".
        const std::string what = err.what();
        const std::string detail = what.size() > e.staging.size() + 2 ? what.substr(e.staging.size() + 2) : what;
        throw IoError(path, detail);
    }
    e.written = true;
}

void OutputSet::commit()
{
    struct Done {
        Entry* entry;
        std::string backup; ///< a hard link to the previous target, "" when there was none
    };
    std::vector<Done> done;
    auto dropBackups = [&] {
        for (const Done& d : done)
            if (!d.backup.empty()) ::unlink(d.backup.c_str());
    };
    for (Entry& e : mEntries) {
        if (!e.written) continue;
        Done d{&e, ""};
        struct stat st {};
        if (::stat(e.target.c_str(), &st) == 0) {
            // Keep the previous file reachable until every rename has succeeded.
            d.backup = uniqueBeside(e.target, ".lskit-old", e.requested);
            ::unlink(d.backup.c_str());
            if (::link(e.target.c_str(), d.backup.c_str()) != 0) d.backup.clear();
        }
        if (::rename(e.staging.c_str(), e.target.c_str()) != 0) {
            const int err = errno;
            if (!d.backup.empty()) ::unlink(d.backup.c_str());
            // Roll back: the earlier targets get their previous contents (or disappear if new).
            for (auto it = done.rbegin(); it != done.rend(); ++it) {
                if (!it->backup.empty()) ::rename(it->backup.c_str(), it->entry->target.c_str());
                else ::unlink(it->entry->target.c_str());
                it->backup.clear();
            }
            removeStaging();
            throw IoError(e.requested, std::string("cannot rename the finished file into place: ") + std::strerror(err));
        }
        if (onStaging) onStaging(e.staging, false);
        e.staging.clear();
        done.push_back(d);
    }
    dropBackups();
    mCommitted = true;
    removeStaging(); // the staging files of paths never written
}

} // namespace lskit
