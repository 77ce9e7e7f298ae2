// SPDX-License-Identifier: Apache-2.0
// The MPI side of `mpirun -np N lskit build` (issue 18): whether this process is one of N ranks,
// and the few messages the distributed build exchanges. mpi_world.cpp is the only file that
// includes <mpi.h> (its own target, lskit_cli_mpi, is the only one that links MPI); built
// without MPI (LSKIT_MPI off) it is a world of one process and the other calls are never made.
//
// The exchange: every rank builds its piece and writes its head (its topology, a few percent of
// its bytes: vdb_merge.h SplitPiece); agree() tells every rank whether all of them succeeded (and
// rank 0 what failed where); gatherBytes() brings the heads to rank 0, which then writes the
// file's head and every piece's topology, then its own leaves, then the others' as their
// LeafReceivers get them: each other rank compresses its leaves into a LeafSender, whose blocks go
// to rank 0 as they fill (non-blocking sends that rank 0 takes when it gets to that rank's
// leaves); release() ends the build.
// Nothing needs a shared file system. All calls are made from the main thread. A rank waiting —
// for the slowest rank in agree(), for a block or the end of its sends, for release() — polls
// for 2 ms, then sleeps between polls: it does not hold a core that a working
// rank (or anyone else on the machine) could use, as OpenMPI's blocking calls would.
#pragma once

#include <cstdint>
#include <ostream>
#include <memory>
#include <stdexcept>
#include <streambuf>
#include <string>
#include <vector>

namespace lskit::cli::mpi {

struct World {
    int rank = 0;
    int size = 1; ///< > 1: lskit runs as one of `size` ranks under mpirun
};

/// True when lskit was built with MPI.
bool available();

/// Wall-clock times (seconds since the epoch, std::chrono::system_clock: comparable across the
/// ranks of one machine) just before and just after MPI's initialization in world(); both 0
/// when MPI was not initialized. For the per-rank timeline of the build's summary.
struct InitTimes {
    double before = 0, after = 0;
};
InitTimes initTimes();

/// Now, on the clock of initTimes() (seconds since the epoch, std::chrono::system_clock), for
/// the timeline's other steps.
double epochSeconds();

/// This process's world. MPI is initialized (once; finalized at exit) only when a launcher's
/// environment is present (OMPI_COMM_WORLD_SIZE, PMIX_RANK, PMI_RANK or PMI_SIZE: mpirun,
/// mpiexec, srun) — a plain `lskit build` does not pay OpenMPI's singleton start-up (≈ 1.7 s
/// here) — and MPI's own world size then decides: 1 is the one-process build.
World world();

/// What agree() found: `code` 0 when every rank succeeded, else the exit code of the lowest
/// failing rank `rank`; on rank 0 the failures' messages, one per distinct message with the
/// ranks that had it ("ranks 0, 1 and 2 of 3").
struct Outcome {
    int code = 0;
    int rank = -1;
    std::vector<std::pair<std::string, std::string>> messages; ///< (which ranks, message), rank 0 only
};

/// Collective: every rank passes its exit code (0: success) and, when it failed, its message.
Outcome agree(int code, const std::string& message);

/// Collective: every rank's `values` (the same count on each), concatenated in rank order on
/// rank 0 (empty elsewhere).
std::vector<double> gather(const std::vector<double>& values);

/// Collective: every rank's `size` bytes at `data`, on rank 0 in rank order (rank 0's own
/// entry empty: it has them); empty elsewhere. For the pieces' heads (their topologies: a few
/// percent of the pieces), which rank 0 needs before it writes anything.
std::vector<std::string> gatherBytes(const char* data, std::size_t size);

/// A rank's failure that rank 0 learnt of while it read that rank's leaves (LeafReceiver).
struct RankFailed : std::runtime_error {
    RankFailed(int rank, int code, const std::string& message) : std::runtime_error(message), rank(rank), code(code) {}
    int rank, code;
};

/// On a rank > 0: a stream buffer whose bytes go to rank 0 in blocks of a few MiB, each sent as
/// soon as it is full (a non-blocking send: rank 0 takes it when it gets to this rank's leaves,
/// reading this rank's memory itself), so that this rank goes on compressing meanwhile. The
/// blocks stay in memory until rank 0 has taken them; blocks it has taken are reused. The bytes
/// of each grid end with endGrid(); fail() tells rank 0 that this rank failed (its exit code
/// and message) instead; finish() waits for every send to complete, without holding a core.
class LeafSender : public std::streambuf {
public:
    LeafSender();
    ~LeafSender() override;
    /// Ends one grid's bytes.
    void endGrid();
    /// Instead of the remaining grids: this rank failed.
    void fail(int code, const std::string& message);
    /// Waits until rank 0 has taken every block; returns the seconds waited.
    double finish();
    /// Bytes sent so far.
    std::uint64_t sent() const { return mSent; }

protected:
    std::streamsize xsputn(const char* s, std::streamsize n) override;
    int_type overflow(int_type c) override;

private:
    struct Impl;
    void flushBlock(int tag);
    std::unique_ptr<Impl> mImpl;
    std::uint64_t mSent = 0;
};

/// On rank 0: rank `rank`'s leaves, as its LeafSender sends them (`grids` grids).
class LeafReceiver {
public:
    LeafReceiver(int rank, std::size_t grids);
    ~LeafReceiver();
    /// Receives the next grid's bytes and writes them to `out` (two blocks in flight: the next
    /// one arrives while this one is written). Throws RankFailed when the rank failed.
    void copyGrid(std::ostream& out);
    /// Receives and drops whatever the rank has still to send (after a failure elsewhere: its
    /// sends must complete before it can be released).
    void drain();

private:
    struct Impl;
    std::unique_ptr<Impl> mImpl;
};

/// On a rank > 0: waits (without holding a core) until rank 0 calls release(); returns the code
/// it released with (0: the file is written).
int awaitRelease();

/// On rank 0: the time its LeafReceivers have spent waiting for bytes so far (seconds).
double receiveWaitSeconds();

/// On rank 0: ends every other rank's awaitRelease() with `code`.
void release(int code);

} // namespace lskit::cli::mpi
