// An attitude estimator in C++ on the filtered topic: a complementary filter that integrates
// the rate of turn and pulls roll and pitch towards the gravity direction of the
// accelerometer. Prints roll and pitch (degrees) every 100 samples and at the end.
//
//   attitude PREFIX ROOT_PATH COUNT     (empty PREFIX/ROOT_PATH: the default instance)
//
// Build (one line): g++ -std=c++17 -I capi/include attitude.cpp target/debug/libmti.a
//        -lpthread -ldl -lm -lrt
#include "mti.hpp"

#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace {
constexpr double kPi = 3.14159265358979323846;
constexpr double kRad2Deg = 180.0 / kPi;
// weight of the gyro integration per sample; the accelerometer corrects the rest
constexpr double kGyroWeight = 0.98;

struct Attitude {
  double roll = 0.0, pitch = 0.0;  // rad
  bool initialised = false;
  uint64_t last_stamp_ns = 0;

  void update(const MtiFilteredImuSample &s) {
    const double ax = s.acc[0], ay = s.acc[1], az = s.acc[2];
    const double acc_roll = std::atan2(ay, az);
    const double acc_pitch = std::atan2(-ax, std::sqrt(ay * ay + az * az));
    if (!initialised || s.stamp_ns <= last_stamp_ns) {
      roll = acc_roll;
      pitch = acc_pitch;
      initialised = true;
    } else {
      const double dt = double(s.stamp_ns - last_stamp_ns) * 1e-9;
      roll = kGyroWeight * (roll + s.gyr[0] * dt) + (1.0 - kGyroWeight) * acc_roll;
      pitch = kGyroWeight * (pitch + s.gyr[1] * dt) + (1.0 - kGyroWeight) * acc_pitch;
    }
    last_stamp_ns = s.stamp_ns;
  }
};
}  // namespace

int main(int argc, char **argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: %s PREFIX ROOT_PATH COUNT\n", argv[0]);
    return 2;
  }
  try {
    mti::Options opts;
    opts.prefix = argv[1];
    opts.root_path = argv[2];
    opts.buffer_size = 4096;
    const long count = std::strtol(argv[3], nullptr, 10);
    mti::Client client("imu0", opts);
    auto sub = client.subscribe_filtered();
    Attitude att;
    for (long i = 0; i < count; i++) {
      auto r = sub.recv_for(std::chrono::seconds(10));
      if (!r) {
        std::fprintf(stderr, "no sample within 10 s after %ld\n", i);
        return 1;
      }
      if (r->info.new_session) att.initialised = false;
      att.update(r->sample);
      if ((i + 1) % 100 == 0)
        std::printf("seq %llu roll %.3f pitch %.3f\n", (unsigned long long)r->sample.seq,
                    att.roll * kRad2Deg, att.pitch * kRad2Deg);
    }
    const MtiStats st = sub.stats();
    std::printf("final roll %.6f pitch %.6f received %llu missed %llu\n", att.roll * kRad2Deg,
                att.pitch * kRad2Deg, (unsigned long long)st.received, (unsigned long long)st.missed);
    // an error is an exception carrying the code
    try {
      mti::Client bad("no/such", opts);
    } catch (const mti::Error &e) {
      std::printf("error %s\n", mti_status_name(e.status()));
    }
  } catch (const mti::Error &e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 1;
  }
  return 0;
}
