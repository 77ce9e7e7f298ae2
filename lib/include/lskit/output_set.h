// SPDX-License-Identifier: Apache-2.0
// lskit/output_set.h — several output files written as one: all of them, or none.
//
// A verb that writes more than one file (build: the .vdb, --mesh, --preview) adds every path
// first, before any work, so that a bad path fails in a second; each file is then written to a
// hidden staging file beside its target (through the usual atomic writers), and commit() renames
// them all into place at the end. When anything fails first, or the set is destroyed without a
// commit, the staging files are removed and every existing target keeps its bytes.
#pragma once

#include <functional>
#include <string>
#include <vector>

namespace lskit {

class OutputSet {
public:
    OutputSet() = default;
    OutputSet(const OutputSet&) = delete;
    OutputSet& operator=(const OutputSet&) = delete;
    /// Removes the staging files of a set that was not committed.
    ~OutputSet();

    /// Checks that `path` can be written and reserves its staging file (in the target's
    /// directory; a symbolic link is followed, as writeAtomically does). Throws IoError when the
    /// directory is missing or unwritable, or the path is a directory, a device, a FIFO or a
    /// socket; InputError when the path (or the file it links to) is already in the set.
    void add(const std::string& path);

    /// Runs `writer(stagingPath)`, which writes the complete file for `path` (an added path) to
    /// the path it is given, e.g. `[&](const std::string& p) { writeVdb(p, grids); }`. An IoError
    /// naming the staging path is rethrown naming `path`.
    void write(const std::string& path, const std::function<void(const std::string& stagingPath)>& writer);

    /// Renames every written file into place (InputError-free: paths were checked by add()). When
    /// a rename fails, the targets already replaced get their previous contents back and IoError
    /// is thrown: all or none. Files added but never written are left alone.
    void commit();

    /// Told every staging path when it is created (true) and when it is gone (false): the CLI
    /// removes the remaining ones when a signal's grace period runs out.
    std::function<void(const std::string& stagingPath, bool exists)> onStaging;

private:
    struct Entry {
        std::string requested, target, staging;
        bool written = false;
    };
    Entry& find(const std::string& path);
    void removeStaging();
    std::vector<Entry> mEntries;
    bool mCommitted = false;
};

} // namespace lskit
