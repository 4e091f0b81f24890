/* Receives COUNT filtered samples of imu0 through the mti C API and prints each one as a line
 * of integers (floating-point values as their IEEE-754 bits in hex), then the subscription's
 * counts. MODE "recv" waits with mti_filtered_recv and a timeout; MODE "epoll" sleeps in
 * epoll on the listener's file descriptor and drains.
 *
 *   filtered_consumer MODE PREFIX ROOT_PATH COUNT
 *
 * Build: cc -std=c11 -I capi/include filtered_consumer.c target/debug/libmti.a \
 *        -lpthread -ldl -lm -lrt
 */
#include "mti.h"

#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/epoll.h>

static uint64_t bits(double v) {
  uint64_t b;
  memcpy(&b, &v, sizeof b);
  return b;
}

static void print_triad(const double *v, size_t n) {
  for (size_t i = 0; i < n; i++) printf(" %016" PRIx64, bits(v[i]));
}

static void print_sample(const MtiFilteredImuSample *s, const MtiRecvInfo *info) {
  printf("sample %" PRIu64 " %" PRIu64 " %" PRIu64 " %" PRIu64 " %" PRIu64 " %" PRIu64
         " %" PRIu32 " %" PRIu32 " %" PRIu32 " %" PRIu32 " %" PRIu64 " %u",
         s->seq, s->session, s->stamp_ns, s->recv_ns, s->raw_publish_ns, s->publish_ns,
         s->algorithm, s->flags, s->present, s->status_word, info->missed_before,
         (unsigned)info->new_session);
  print_triad(s->acc, 3);
  print_triad(s->gyr, 3);
  print_triad(s->mag, 3);
  print_triad(&s->temperature, 1);
  print_triad(s->alpha, 6);
  print_triad(s->r_hat, 6);
  print_triad(s->noise_std, 6);
  print_triad(s->smoothing_tau_s, 6);
  printf("\n");
}

static int check(MtiStatus st, const char *what) {
  if (st < 0) {
    fprintf(stderr, "%s: %s: %s\n", what, mti_status_name(st), mti_last_error_message());
    return 1;
  }
  return 0;
}

int main(int argc, char **argv) {
  if (argc != 5) {
    fprintf(stderr, "usage: %s recv|epoll PREFIX ROOT_PATH COUNT\n", argv[0]);
    return 2;
  }
  const int use_epoll = strcmp(argv[1], "epoll") == 0;
  const long count = strtol(argv[4], NULL, 10);
  /* a queue of 4096 samples: a loaded machine may stall this process for seconds */
  MtiClientOptions opts = {argv[2], argv[3], 4096, 0};
  MtiClient *client = NULL;
  if (check(mti_client_open("imu0", &opts, &client), "mti_client_open")) return 1;
  MtiFilteredSubscription *sub = NULL;
  if (check(mti_subscribe_filtered(client, &sub), "mti_subscribe_filtered")) return 1;

  long got = 0;
  if (use_epoll) {
    int ep = epoll_create1(0);
    struct epoll_event ev = {.events = EPOLLIN};
    if (ep < 0 || epoll_ctl(ep, EPOLL_CTL_ADD, mti_filtered_listener_fd(sub), &ev) != 0) {
      perror("epoll");
      return 1;
    }
    MtiFilteredImuSample batch[32];
    MtiRecvInfo infos[32];
    while (got < count) {
      struct epoll_event out;
      int n = epoll_wait(ep, &out, 1, 10000);
      if (n <= 0) {
        fprintf(stderr, "epoll_wait: no wake-up within 10 s after %ld samples\n", got);
        return 1;
      }
      int state = 0;
      if (check(mti_filtered_publisher_state(sub, &state), "publisher_state")) return 1;
      size_t k = 0;
      do {
        if (check(mti_filtered_drain(sub, batch, infos, 32, &k), "mti_filtered_drain")) return 1;
        for (size_t i = 0; i < k && got < count; i++, got++) print_sample(&batch[i], &infos[i]);
      } while (k == 32 && got < count);
    }
  } else {
    while (got < count) {
      MtiFilteredImuSample s;
      MtiRecvInfo info;
      MtiStatus st = mti_filtered_recv(sub, 10 * 1000 * 1000, &s, &info);
      if (check(st, "mti_filtered_recv")) return 1;
      if (st == MTI_EMPTY) {
        fprintf(stderr, "no sample within 10 s after %ld samples\n", got);
        return 1;
      }
      print_sample(&s, &info);
      got++;
    }
  }
  MtiStats stats;
  if (check(mti_filtered_stats(sub, &stats), "mti_filtered_stats")) return 1;
  printf("stats %" PRIu64 " %" PRIu64 " %" PRIu64 " %" PRIu64 " %" PRIu64 "\n", stats.received,
         stats.missed, stats.sessions, stats.backwards, stats.invalid);
  /* a non-blocking receive returns at once, with a sample or MTI_EMPTY */
  MtiFilteredImuSample extra;
  printf("nonblocking %s\n", mti_status_name(mti_filtered_recv(sub, 0, &extra, NULL)));
  /* error reporting: a bad device name is a code and a message */
  MtiClient *bad = NULL;
  MtiStatus st = mti_client_open("no/such", &opts, &bad);
  printf("bad_device %s %d\n", mti_status_name(st), strstr(mti_last_error_message(), "no/such") != NULL);
  mti_filtered_close(sub);
  mti_client_close(client);
  return 0;
}
