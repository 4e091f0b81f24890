// mti-shm C++17 wrapper over the C API in mti.h: RAII ownership of the client and its
// subscriptions, errors as exceptions (mti::Error with the status code and message),
// optional samples instead of status codes. Header-only; link libmti as for C.
//
// A client and its subscriptions stay on the thread that created them. Destroy the
// subscriptions before their client (declare them after it).
#ifndef MTI_HPP
#define MTI_HPP

#include "mti.h"

#include <chrono>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace mti {

/// A failed call: the status code (MTI_ERR_*) and the library's message.
class Error : public std::runtime_error {
 public:
  Error(MtiStatus status, const std::string &what)
      : std::runtime_error(what + ": " + mti_status_name(status) + ": " + mti_last_error_message()),
        status_(status) {}
  /// The status code.
  MtiStatus status() const noexcept { return status_; }

 private:
  MtiStatus status_;
};

namespace detail {
inline MtiStatus check(MtiStatus s, const char *what) {
  if (s < 0) throw Error(s, what);
  return s;
}
inline int64_t micros(std::chrono::microseconds d) { return d.count() < 0 ? 0 : d.count(); }
}  // namespace detail

/// A received sample and what came with it.
template <typename Sample>
struct Received {
  /// The sample, copied out of shared memory.
  Sample sample;
  /// Missed / invalid counts before it, new-session mark.
  MtiRecvInfo info;
};

/// Where to find the iceoryx2 instance and how to receive.
struct Options {
  /// `[transport] prefix`; empty: the default.
  std::string prefix;
  /// `[transport] root_path`; empty: the default.
  std::string root_path;
  /// Subscription queue, samples; 0: the default.
  uint32_t buffer_size = 0;
};

template <typename Sample, typename Handle, MtiStatus (*Recv)(Handle *, int64_t, Sample *, MtiRecvInfo *),
          MtiStatus (*Drain)(Handle *, Sample *, MtiRecvInfo *, size_t, size_t *),
          MtiStatus (*Stats)(const Handle *, MtiStats *), int (*Fd)(const Handle *),
          MtiStatus (*State)(Handle *, int32_t *), void (*Close)(Handle *)>
class Subscription {
 public:
  explicit Subscription(Handle *h) : h_(h) {}
  Subscription(const Subscription &) = delete;
  Subscription &operator=(const Subscription &) = delete;
  Subscription(Subscription &&o) noexcept : h_(std::exchange(o.h_, nullptr)) {}
  Subscription &operator=(Subscription &&o) noexcept {
    if (this != &o) {
      Close(h_);
      h_ = std::exchange(o.h_, nullptr);
    }
    return *this;
  }
  ~Subscription() { Close(h_); }

  /// Waits for the next sample.
  Received<Sample> recv() {
    Received<Sample> r{};
    detail::check(Recv(h_, -1, &r.sample, &r.info), "mti recv");
    return r;
  }
  /// Waits up to `timeout` for the next sample.
  std::optional<Received<Sample>> recv_for(std::chrono::microseconds timeout) {
    Received<Sample> r{};
    const int64_t us = detail::micros(timeout);
    // 0 would mean "do not wait"; a zero timeout is try_recv
    if (detail::check(Recv(h_, us, &r.sample, &r.info), "mti recv") == MTI_EMPTY) return std::nullopt;
    return r;
  }
  /// The next sample if one is queued.
  std::optional<Received<Sample>> try_recv() { return recv_for(std::chrono::microseconds(0)); }
  /// Every sample queued now (appended to `out`); returns how many.
  size_t drain(std::vector<Sample> &out) {
    Sample batch[32];
    size_t total = 0, n = 0;
    do {
      detail::check(Drain(h_, batch, nullptr, 32, &n), "mti drain");
      out.insert(out.end(), batch, batch + n);
      total += n;
    } while (n == 32);
    return total;
  }
  /// The loss accounting so far.
  MtiStats stats() const {
    MtiStats s{};
    detail::check(Stats(h_, &s), "mti stats");
    return s;
  }
  /// The listener's file descriptor for epoll/poll (do not close it).
  int listener_fd() const { return Fd(h_); }
  /// Reads and clears pending publisher notifications; one of MTI_PUBLISHER_*.
  int32_t publisher_state() {
    int32_t s = 0;
    detail::check(State(h_, &s), "mti publisher state");
    return s;
  }

 private:
  Handle *h_;
};

/// A subscription to `mti/<device>/raw`.
using RawSubscription = Subscription<MtiRawImuSample, MtiRawSubscription, mti_raw_recv, mti_raw_drain,
                                     mti_raw_stats, mti_raw_listener_fd, mti_raw_publisher_state,
                                     mti_raw_close>;
/// A subscription to `mti/<device>/filtered`.
using FilteredSubscription =
    Subscription<MtiFilteredImuSample, MtiFilteredSubscription, mti_filtered_recv, mti_filtered_drain,
                 mti_filtered_stats, mti_filtered_listener_fd, mti_filtered_publisher_state,
                 mti_filtered_close>;

/// A subscription to `mti/<device>/device`.
class DeviceSubscription {
 public:
  explicit DeviceSubscription(MtiDeviceSubscription *h) : h_(h) {}
  DeviceSubscription(const DeviceSubscription &) = delete;
  DeviceSubscription &operator=(const DeviceSubscription &) = delete;
  DeviceSubscription(DeviceSubscription &&o) noexcept : h_(std::exchange(o.h_, nullptr)) {}
  ~DeviceSubscription() { mti_device_close(h_); }
  /// The newest device information (a JSON object of strings) since the last call, if any.
  std::optional<std::string> latest() {
    std::string buf(8192, '\0');
    size_t len = 0;
    if (detail::check(mti_device_latest(h_, buf.data(), buf.size(), &len, nullptr), "mti device") ==
        MTI_EMPTY)
      return std::nullopt;
    buf.resize(len);
    return buf;
  }

 private:
  MtiDeviceSubscription *h_;
};

/// A client of one device.
class Client {
 public:
  explicit Client(const std::string &device, const Options &o = {}) {
    MtiClientOptions c{o.prefix.empty() ? nullptr : o.prefix.c_str(),
                       o.root_path.empty() ? nullptr : o.root_path.c_str(), o.buffer_size, 0};
    detail::check(mti_client_open(device.c_str(), &c, &h_), "mti_client_open");
  }
  Client(const Client &) = delete;
  Client &operator=(const Client &) = delete;
  Client(Client &&o) noexcept : h_(std::exchange(o.h_, nullptr)) {}
  ~Client() { mti_client_close(h_); }

  RawSubscription subscribe_raw() {
    MtiRawSubscription *s = nullptr;
    detail::check(mti_subscribe_raw(h_, &s), "mti_subscribe_raw");
    return RawSubscription(s);
  }
  FilteredSubscription subscribe_filtered() {
    MtiFilteredSubscription *s = nullptr;
    detail::check(mti_subscribe_filtered(h_, &s), "mti_subscribe_filtered");
    return FilteredSubscription(s);
  }
  DeviceSubscription subscribe_device() {
    MtiDeviceSubscription *s = nullptr;
    detail::check(mti_subscribe_device(h_, &s), "mti_subscribe_device");
    return DeviceSubscription(s);
  }

 private:
  MtiClient *h_ = nullptr;
};

}  // namespace mti

#endif  // MTI_HPP
