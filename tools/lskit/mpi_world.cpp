// SPDX-License-Identifier: Apache-2.0
#include "mpi_world.h"

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <deque>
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

constexpr int kTagRelease = 18001; ///< rank 0 → rank r: {exit code, -1}: the end of the build (release())
constexpr int kTagData = 18002;    ///< rank r → rank 0: a block of leaves (LeafSender)
constexpr int kTagHead = 18003;    ///< rank r → rank 0: its piece's head (gatherBytes)
constexpr int kTagEnd = 18004;     ///< rank r → rank 0: the end of one grid's leaves (no bytes)
constexpr int kTagFail = 18005;    ///< rank r → rank 0: it failed (exit code, 4 bytes, then its message)
/// Bytes of a LeafSender's blocks: a few round trips per 10 MiB, and a block taken by rank 0
/// is back for reuse long before the sender needs many.
constexpr std::size_t kLeafBlockBytes = 4 << 20;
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
/// rank that waits — for the slowest rank to finish its piece (agree()), for another rank's next
/// block (LeafReceiver), for its sends (LeafSender) or for release (awaitRelease()) — would take
/// CPU from the ranks still working whenever the machine has fewer free cores than ranks (a loaded or oversubscribed machine). This polls at full speed for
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

int awaitRelease()
{
    std::int64_t request[2] = {0, 0};
    MPI_Request pending = MPI_REQUEST_NULL;
    MPI_Irecv(request, 2, MPI_INT64_T, 0, kTagRelease, MPI_COMM_WORLD, &pending);
    waitPolitely(pending, MPI_STATUS_IGNORE);
    return int(request[0]);
}

std::vector<std::string> gatherBytes(const char* data, std::size_t size)
{
    const World w = world();
    const std::vector<double> sizes = gather({double(size)});
    constexpr std::size_t kPart = std::size_t(1) << 30; // (MPI counts are ints)
    std::vector<std::string> all;
    std::vector<MPI_Request> requests;
    if (w.rank == 0) {
        all.resize(std::size_t(w.size));
        for (int r = 1; r < w.size; ++r) {
            std::string& b = all[std::size_t(r)];
            b.resize(std::size_t(sizes[std::size_t(r)]));
            for (std::size_t at = 0; at < b.size(); at += kPart) {
                requests.emplace_back();
                MPI_Irecv(b.data() + at, int(std::min(kPart, b.size() - at)), MPI_BYTE, r, kTagHead, MPI_COMM_WORLD, &requests.back());
            }
        }
    } else {
        for (std::size_t at = 0; at < size; at += kPart) {
            requests.emplace_back();
            MPI_Isend(data + at, int(std::min(kPart, size - at)), MPI_BYTE, 0, kTagHead, MPI_COMM_WORLD, &requests.back());
        }
    }
    for (MPI_Request& q : requests) waitPolitely(q, MPI_STATUS_IGNORE);
    return all;
}

struct LeafSender::Impl {
    struct Block {
        std::unique_ptr<char[]> bytes; // (none for an end or a failure without message)
        MPI_Request request = MPI_REQUEST_NULL;
    };
    std::vector<std::unique_ptr<char[]>> spare; ///< blocks rank 0 has taken
    std::deque<Block> pending;                  ///< sent, not yet taken (in order)
    std::unique_ptr<char[]> current;
    bool failed = false;
    /// Takes back the blocks whose sends have completed.
    void reap()
    {
        while (!pending.empty()) {
            int done = 0;
            MPI_Test(&pending.front().request, &done, MPI_STATUS_IGNORE);
            if (!done) return;
            if (pending.front().bytes) spare.push_back(std::move(pending.front().bytes));
            pending.pop_front();
        }
    }
    std::unique_ptr<char[]> fresh()
    {
        reap();
        if (spare.empty()) return std::unique_ptr<char[]>(new char[kLeafBlockBytes]); // (not zero-filled)
        std::unique_ptr<char[]> b = std::move(spare.back());
        spare.pop_back();
        return b;
    }
    void send(std::unique_ptr<char[]> bytes, std::size_t n, int tag)
    {
        pending.emplace_back();
        Block& b = pending.back();
        b.bytes = std::move(bytes);
        MPI_Isend(b.bytes ? b.bytes.get() : nullptr, int(n), MPI_BYTE, 0, tag, MPI_COMM_WORLD, &b.request);
    }
};

LeafSender::LeafSender() : mImpl(std::make_unique<Impl>())
{
    mImpl->current = mImpl->fresh();
    setp(mImpl->current.get(), mImpl->current.get() + kLeafBlockBytes);
}

LeafSender::~LeafSender()
{
    if (!mImpl->pending.empty()) finish(); // (their bytes must stay until rank 0 has them)
}

void LeafSender::flushBlock(int tag)
{
    const std::size_t n = std::size_t(pptr() - pbase());
    if (n > 0) {
        mImpl->send(std::move(mImpl->current), n, kTagData);
        mSent += n;
        mImpl->current = mImpl->fresh();
        setp(mImpl->current.get(), mImpl->current.get() + kLeafBlockBytes);
    }
    if (tag != kTagData) mImpl->send(nullptr, 0, tag);
}

std::streamsize LeafSender::xsputn(const char* s, std::streamsize n)
{
    if (mImpl->failed) return 0;
    std::streamsize done = 0;
    while (done < n) {
        if (pptr() == epptr()) flushBlock(kTagData);
        const std::streamsize k = std::min<std::streamsize>(n - done, epptr() - pptr());
        std::memcpy(pptr(), s + done, std::size_t(k));
        pbump(int(k));
        done += k;
    }
    return n;
}

LeafSender::int_type LeafSender::overflow(int_type c)
{
    if (mImpl->failed) return traits_type::eof();
    if (pptr() == epptr()) flushBlock(kTagData);
    if (!traits_type::eq_int_type(c, traits_type::eof())) {
        *pptr() = traits_type::to_char_type(c);
        pbump(1);
    }
    return traits_type::not_eof(c);
}

void LeafSender::endGrid()
{
    if (!mImpl->failed) flushBlock(kTagEnd);
}

void LeafSender::fail(int code, const std::string& message)
{
    if (mImpl->failed) return;
    mImpl->failed = true;
    setp(nullptr, nullptr); // (the block being filled is dropped)
    std::unique_ptr<char[]> b(new char[4 + message.size()]);
    const std::int32_t c = code;
    std::memcpy(b.get(), &c, 4);
    std::memcpy(b.get() + 4, message.data(), message.size());
    mImpl->send(std::move(b), 4 + message.size(), kTagFail);
}

double LeafSender::finish()
{
    const auto t0 = std::chrono::steady_clock::now();
    for (Impl::Block& b : mImpl->pending) waitPolitely(b.request, MPI_STATUS_IGNORE);
    mImpl->pending.clear();
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

struct LeafReceiver::Impl {
    int rank;
    std::size_t grids, ended = 0;
    bool finished = false; ///< every grid ended, or the rank failed: nothing more comes
    std::vector<char> buf[2];
    int slot = 0;
    bool posted = false;
    MPI_Request request = MPI_REQUEST_NULL;
    void post()
    {
        MPI_Irecv(buf[slot].data(), int(kLeafBlockBytes), MPI_BYTE, rank, MPI_ANY_TAG, MPI_COMM_WORLD, &request);
        posted = true;
    }
    /// Waits for the posted block; its tag and byte count; the block is in buf[got].
    int wait(int& count, int& got)
    {
        if (!posted) post();
        MPI_Status status;
        {
            Timed timed{gReceiveWait};
            waitPolitely(request, &status);
        }
        posted = false;
        MPI_Get_count(&status, MPI_BYTE, &count);
        got = slot;
        return status.MPI_TAG;
    }
    /// After block `tag`: the next one is asked for (into the other buffer) when more come.
    void next(int tag)
    {
        if (tag == kTagEnd && ++ended == grids) finished = true;
        if (tag == kTagFail) finished = true;
        if (finished) return;
        slot ^= 1;
        post();
    }
};

LeafReceiver::LeafReceiver(int rank, std::size_t grids) : mImpl(std::make_unique<Impl>())
{
    mImpl->rank = rank;
    mImpl->grids = grids;
    mImpl->finished = grids == 0;
    for (auto& b : mImpl->buf) b.resize(kLeafBlockBytes);
}

LeafReceiver::~LeafReceiver()
{
    if (mImpl->posted) {
        MPI_Cancel(&mImpl->request);
        MPI_Wait(&mImpl->request, MPI_STATUS_IGNORE);
    }
}

void LeafReceiver::copyGrid(std::ostream& out)
{
    if (mImpl->finished) throw std::logic_error("LeafReceiver::copyGrid past the rank's last grid");
    for (;;) {
        int count = 0, got = 0;
        const int tag = mImpl->wait(count, got);
        mImpl->next(tag);
        if (tag == kTagData) {
            out.write(mImpl->buf[got].data(), count); // (while the next block arrives)
            continue;
        }
        if (tag == kTagEnd) return;
        std::int32_t code = 1;
        if (count >= 4) std::memcpy(&code, mImpl->buf[got].data(), 4);
        const std::string message(mImpl->buf[got].data() + std::min(count, 4), std::size_t(std::max(count - 4, 0)));
        throw RankFailed(mImpl->rank, code, message);
    }
}

void LeafReceiver::drain()
{
    while (!mImpl->finished) {
        int count = 0, got = 0;
        mImpl->next(mImpl->wait(count, got));
    }
}

void release(int code)
{
    const World w = world();
    for (int r = 1; r < w.size; ++r) {
        std::int64_t request[2] = {code, -1};
        MPI_Send(request, 2, MPI_INT64_T, r, kTagRelease, MPI_COMM_WORLD);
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
int awaitRelease() { throw std::logic_error("mpi::awaitRelease without MPI"); }
double receiveWaitSeconds() { return 0; }
std::vector<std::string> gatherBytes(const char*, std::size_t) { return {std::string()}; }
struct LeafSender::Impl {};
LeafSender::LeafSender() { throw std::logic_error("mpi::LeafSender without MPI"); }
LeafSender::~LeafSender() = default;
void LeafSender::endGrid() {}
void LeafSender::fail(int, const std::string&) {}
double LeafSender::finish() { return 0; }
void LeafSender::flushBlock(int) {}
std::streamsize LeafSender::xsputn(const char*, std::streamsize) { return 0; }
LeafSender::int_type LeafSender::overflow(int_type) { return traits_type::eof(); }
struct LeafReceiver::Impl {};
LeafReceiver::LeafReceiver(int, std::size_t) { throw std::logic_error("mpi::LeafReceiver without MPI"); }
LeafReceiver::~LeafReceiver() = default;
void LeafReceiver::copyGrid(std::ostream&) {}
void LeafReceiver::drain() {}
void release(int) {}

#endif

} // namespace lskit::cli::mpi
