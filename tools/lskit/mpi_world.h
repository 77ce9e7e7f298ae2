// SPDX-License-Identifier: Apache-2.0
// The MPI side of `mpirun -np N lskit build` (issue 18): whether this process is one of N ranks,
// and the few messages the distributed build exchanges. mpi_world.cpp is the only file that
// includes <mpi.h> (its own target, lskit_cli_mpi, is the only one that links MPI); built
// without MPI (LSKIT_MPI off) it is a world of one process and the other calls are never made.
//
// The exchange: every rank builds its piece and serializes it in memory; agree() tells every
// rank whether all of them succeeded (and rank 0 what failed where); then rank 0 reads the other
// ranks' pieces through remoteStream() — blocks of a few MiB it asks for, which the rank
// answers from its bytes in serve(); the stream asks for the next block before it hands out the
// current one, so that the rank sends while rank 0 writes — and writes the one file; release()
// ends the serving.
// Nothing needs a shared file system. All calls are made from the main thread. A rank waiting —
// for the slowest rank in agree(), for rank 0's next request or for the end of a send in
// serve() — polls for 2 ms, then sleeps between polls: it does not hold a core that a working
// rank (or anyone else on the machine) could use, as OpenMPI's blocking calls would.
#pragma once

#include <cstdint>
#include <istream>
#include <memory>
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

/// On a rank > 0: answers rank 0's reads of the `size` bytes at `data` (sent from there, not
/// copied) until rank 0 calls release(); returns the code it released with (0: the file is written).
/// `sendSeconds`, when given, receives the time spent in the sends (not in waiting for requests).
int serve(const char* data, std::size_t size, double* sendSeconds = nullptr);

/// On rank 0: the time its remote streams have spent waiting for bytes so far (seconds).
double receiveWaitSeconds();

/// On rank 0: a seekable stream over the `size` bytes rank `rank` serves.
std::unique_ptr<std::istream> remoteStream(int rank, std::uint64_t size);

/// On rank 0: ends every other rank's serve() with `code`.
void release(int code);

} // namespace lskit::cli::mpi
