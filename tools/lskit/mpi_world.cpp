// SPDX-License-Identifier: Apache-2.0
#include "mpi_world.h"

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <map>
#include <stdexcept>
#include <streambuf>
#include <thread>

#ifdef LSKIT_HAVE_MPI
// The C API only: not OpenMPI's or MPICH's (deprecated) C++ bindings, which need their own library.
#define OMPI_SKIP_MPICXX 1
#define MPICH_SKIP_MPICXX 1
#include <mpi.h>
#endif

namespace lskit::cli::mpi {

double epochSeconds()
{
    return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

#ifdef LSKIT_HAVE_MPI

namespace {

constexpr int kTagRequest = 18001; ///< rank 0 → rank r: {offset, length} (length < 0: release, offset = code)
constexpr int kTagData = 18002;    ///< rank r → rank 0: the bytes asked for
/// Bytes rank 0 asks for at once: large enough that the round trip is small beside the copy.
constexpr std::int64_t kBlockBytes = 4 << 20;

/// Rank 0's time waiting for remote bytes (receiveWaitSeconds()).
double gReceiveWait = 0;
/// world()'s MPI initialization (initTimes()).
InitTimes gInit;

/// Adds the time from its construction to its destruction to `total`.
struct Timed {
    double& total;
    std::chrono::steady_clock::time_point t0 = std::chrono::steady_clock::now();
    ~Timed() { total += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); }
};

/// MPI_Wait(request) without holding a core: OpenMPI's blocking calls poll without rest, so a
/// rank that waits — for the slowest rank to finish its piece (agree()), for rank 0's next
/// request (serve()) — would take CPU from the ranks still working whenever the machine has
/// fewer free cores than ranks (a loaded or oversubscribed machine). This polls at full speed for
/// the first 2 ms (the gaps between the blocks of a transfer stay that fast), then sleeps 0.2 ms
/// between polls, 1 ms after 20 ms.
void waitPolitely(MPI_Request& request, MPI_Status* status)
{
    const auto start = std::chrono::steady_clock::now();
    for (;;) {
        int done = 0;
        MPI_Test(&request, &done, status);
        if (done) return;
        const double waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        if (waited < 0.002) continue;
        std::this_thread::sleep_for(std::chrono::microseconds(waited < 0.02 ? 200 : 1000));
    }
}

bool launchedByMpi()
{
    for (const char* name : {"OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_RANK", "PMI_SIZE"})
        if (std::getenv(name)) return true;
    return false;
}

void finalize()
{
    int done = 0;
    MPI_Finalized(&done);
    if (!done) MPI_Finalize();
}

/// Reads a rank's bytes block by block; seeks move within the block or start a new one. Reading
/// front to back (the merge's copy), the next block is asked for (a non-blocking receive into a
/// second buffer) as soon as a block arrives, so that the rank's send overlaps rank 0's use of
/// the block; a seek elsewhere waits for that block and drops it.
class RemoteBuf : public std::streambuf {
public:
    RemoteBuf(int rank, std::int64_t size)
        : mRank(rank), mSize(size), mBuf(std::size_t(kBlockBytes)), mNext(std::size_t(kBlockBytes))
    {
        setg(mBuf.data(), mBuf.data(), mBuf.data());
    }
    ~RemoteBuf() override { waitNext(); }

protected:
    int_type underflow() override
    {
        if (gptr() < egptr()) return traits_type::to_int_type(*gptr());
        const std::int64_t pos = position();
        if (pos >= mSize) return traits_type::eof();
        int got = 0;
        Timed timed{gReceiveWait};
        if (mPending && mNextStart == pos) {
            got = waitNext();
            mBuf.swap(mNext);
        } else {
            waitNext();
            std::int64_t request[2] = {pos, std::min(kBlockBytes, mSize - pos)};
            MPI_Send(request, 2, MPI_INT64_T, mRank, kTagRequest, MPI_COMM_WORLD);
            MPI_Status status;
            MPI_Recv(mBuf.data(), int(request[1]), MPI_BYTE, mRank, kTagData, MPI_COMM_WORLD, &status);
            MPI_Get_count(&status, MPI_BYTE, &got);
        }
        mStart = pos;
        setg(mBuf.data(), mBuf.data(), mBuf.data() + got);
        if (got > 0 && pos + got < mSize) askNext(pos + got);
        return got > 0 ? traits_type::to_int_type(*gptr()) : traits_type::eof();
    }
    pos_type seekoff(off_type off, std::ios_base::seekdir dir, std::ios_base::openmode) override
    {
        const std::int64_t base = dir == std::ios_base::beg ? 0 : dir == std::ios_base::cur ? position() : mSize;
        return seekTo(base + std::int64_t(off));
    }
    pos_type seekpos(pos_type pos, std::ios_base::openmode) override { return seekTo(std::int64_t(pos)); }

private:
    /// Asks for the block at `pos` into mNext (non-blocking).
    void askNext(std::int64_t pos)
    {
        mNextRequest[0] = pos;
        mNextRequest[1] = std::min(kBlockBytes, mSize - pos);
        MPI_Irecv(mNext.data(), int(mNextRequest[1]), MPI_BYTE, mRank, kTagData, MPI_COMM_WORLD, &mRecv);
        MPI_Send(mNextRequest, 2, MPI_INT64_T, mRank, kTagRequest, MPI_COMM_WORLD);
        mNextStart = pos;
        mPending = true;
    }
    /// Waits for the block asked for, if any; its byte count.
    int waitNext()
    {
        if (!mPending) return 0;
        MPI_Status status;
        MPI_Wait(&mRecv, &status);
        mPending = false;
        int got = 0;
        MPI_Get_count(&status, MPI_BYTE, &got);
        return got;
    }
    std::int64_t position() const { return mStart + (gptr() - eback()); }
    pos_type seekTo(std::int64_t pos)
    {
        if (pos < 0 || pos > mSize) return pos_type(off_type(-1));
        if (pos >= mStart && pos <= mStart + (egptr() - eback())) {
            setg(eback(), eback() + (pos - mStart), egptr());
        } else {
            mStart = pos;
            setg(mBuf.data(), mBuf.data(), mBuf.data());
        }
        return pos_type(off_type(pos));
    }
    int mRank;
    std::int64_t mSize, mStart = 0;
    std::vector<char> mBuf, mNext;
    bool mPending = false;
    std::int64_t mNextStart = -1;
    std::int64_t mNextRequest[2] = {0, 0};
    MPI_Request mRecv = MPI_REQUEST_NULL;
};

class RemoteStream : public std::istream {
public:
    RemoteStream(int rank, std::int64_t size) : std::istream(nullptr), mBuf(rank, size) { rdbuf(&mBuf); }

private:
    RemoteBuf mBuf;
};

std::string rankList(const std::vector<int>& ranks, int size)
{
    std::string s = ranks.size() == 1 ? "rank " : "ranks ";
    for (std::size_t i = 0; i < ranks.size(); ++i)
        s += (i == 0 ? "" : i + 1 == ranks.size() ? " and " : ", ") + std::to_string(ranks[i]);
    return s + " of " + std::to_string(size);
}

} // namespace

bool available() { return true; }

InitTimes initTimes() { return gInit; }

World world()
{
    static const World w = [] {
        World r;
        if (!launchedByMpi()) return r;
        int provided = 0;
        gInit.before = epochSeconds();
        MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided);
        gInit.after = epochSeconds();
        std::atexit(finalize);
        MPI_Comm_rank(MPI_COMM_WORLD, &r.rank);
        MPI_Comm_size(MPI_COMM_WORLD, &r.size);
        return r;
    }();
    return w;
}

Outcome agree(int code, const std::string& message)
{
    const World w = world();
    std::vector<int> codes(std::size_t(w.size), 0);
    MPI_Request request = MPI_REQUEST_NULL;
    MPI_Iallgather(&code, 1, MPI_INT, codes.data(), 1, MPI_INT, MPI_COMM_WORLD, &request);
    waitPolitely(request, MPI_STATUS_IGNORE); // (the ranks that finished first wait here for the slowest)
    Outcome out;
    for (int r = 0; r < w.size && out.rank < 0; ++r)
        if (codes[std::size_t(r)] != 0) out.rank = r, out.code = codes[std::size_t(r)];
    if (out.code == 0) return out;
    // The messages to rank 0: their lengths, then their bytes.
    const std::string mine = code != 0 ? message : std::string();
    int length = int(mine.size());
    std::vector<int> lengths(std::size_t(w.size), 0), offsets(std::size_t(w.size), 0);
    MPI_Gather(&length, 1, MPI_INT, lengths.data(), 1, MPI_INT, 0, MPI_COMM_WORLD);
    int total = 0;
    for (int r = 0; r < w.size; ++r) offsets[std::size_t(r)] = total, total += lengths[std::size_t(r)];
    std::string all(std::size_t(std::max(total, 1)), '\0');
    MPI_Gatherv(mine.data(), length, MPI_CHAR, all.data(), lengths.data(), offsets.data(), MPI_CHAR, 0, MPI_COMM_WORLD);
    if (w.rank != 0) return out;
    std::vector<std::pair<std::string, std::vector<int>>> distinct; // in the order of their first rank
    for (int r = 0; r < w.size; ++r) {
        if (codes[std::size_t(r)] == 0) continue;
        const std::string m = all.substr(std::size_t(offsets[std::size_t(r)]), std::size_t(lengths[std::size_t(r)]));
        auto it = std::find_if(distinct.begin(), distinct.end(), [&](const auto& d) { return d.first == m; });
        if (it == distinct.end()) distinct.push_back({m, {r}});
        else it->second.push_back(r);
    }
    for (const auto& [m, ranks] : distinct) out.messages.push_back({rankList(ranks, w.size), m});
    return out;
}

std::vector<double> gather(const std::vector<double>& values)
{
    const World w = world();
    std::vector<double> all(w.rank == 0 ? values.size() * std::size_t(w.size) : 0);
    MPI_Gather(values.data(), int(values.size()), MPI_DOUBLE, all.data(), int(values.size()), MPI_DOUBLE, 0, MPI_COMM_WORLD);
    return all;
}

double receiveWaitSeconds() { return gReceiveWait; }

int serve(const char* data, std::size_t bytes, double* sendSeconds)
{
    double sending = 0;
    for (;;) {
        std::int64_t request[2] = {0, 0};
        MPI_Request pending = MPI_REQUEST_NULL;
        MPI_Irecv(request, 2, MPI_INT64_T, 0, kTagRequest, MPI_COMM_WORLD, &pending);
        waitPolitely(pending, MPI_STATUS_IGNORE);
        if (request[1] < 0) {
            if (sendSeconds) *sendSeconds = sending;
            return int(request[0]);
        }
        const std::int64_t size = std::int64_t(bytes);
        const std::int64_t from = std::clamp<std::int64_t>(request[0], 0, size);
        const std::int64_t n = std::clamp<std::int64_t>(request[1], 0, size - from);
        Timed timed{sending};
        // (A block of 4 MiB goes by rendezvous: the send ends when rank 0, back in MPI after
        // writing the block before, has copied it — shared memory: rank 0 reads this rank's
        // memory itself. A blocking send would spin all that while.)
        MPI_Request sent = MPI_REQUEST_NULL;
        MPI_Isend(data + from, int(n), MPI_BYTE, 0, kTagData, MPI_COMM_WORLD, &sent);
        waitPolitely(sent, MPI_STATUS_IGNORE);
    }
}

std::unique_ptr<std::istream> remoteStream(int rank, std::uint64_t size)
{
    return std::make_unique<RemoteStream>(rank, std::int64_t(size));
}

void release(int code)
{
    const World w = world();
    for (int r = 1; r < w.size; ++r) {
        std::int64_t request[2] = {code, -1};
        MPI_Send(request, 2, MPI_INT64_T, r, kTagRequest, MPI_COMM_WORLD);
    }
}

#else // without MPI: a world of one process

bool available() { return false; }
InitTimes initTimes() { return {}; }
World world() { return {}; }
Outcome agree(int code, const std::string& message)
{
    Outcome out;
    if (code != 0) out = {code, 0, {{"rank 0 of 1", message}}};
    return out;
}
std::vector<double> gather(const std::vector<double>& values) { return values; }
int serve(const char*, std::size_t, double*) { throw std::logic_error("mpi::serve without MPI"); }
double receiveWaitSeconds() { return 0; }
std::unique_ptr<std::istream> remoteStream(int, std::uint64_t) { throw std::logic_error("mpi::remoteStream without MPI"); }
void release(int) {}

#endif

} // namespace lskit::cli::mpi
