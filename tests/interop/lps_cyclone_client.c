/* A client of lps_node written the way a Cyclone DDS user would write it
 * (issue 16): C API, types from idl/lps.idl and idl/ros2/ros2_msgs.idl
 * compiled by Cyclone's idlc, nothing from LPS's C++ code.
 *
 *   lps_cyclone_client drive --domain D --timing sim.csv --tx ID --ns /lps --out DIR [--tf]
 *     A default-QoS writer publishes the revolutions of sim.csv on lps/timing
 *     in real time, their hub times shifted so that hub time = this host's
 *     CLOCK_REALTIME (DIR/published.csv: the timings as sent). It reads back
 *     lps/pose and, with the topic and type names an rmw_cyclonedds node
 *     uses, rt<ns>/tx<ID>/pose (a ROS 2 default subscriber: reliable, keep
 *     last 10; and a sensor-data one: best effort, keep last 5),
 *     rt<ns>/tx<ID>/twist and, with --tf, rt/tf. Everything received goes to
 *     DIR/<name>.csv (check_interop.py compares it with lps_solve).
 *
 *   lps_cyclone_client xcdr2 --domain D --timing sim.csv --tx ID --out DIR
 *     The same revolutions from a writer that offers XCDR2 only, for 3 s,
 *     then the node's last lps/health sample to DIR/health.txt and this
 *     writer's offered-incompatible-QoS status.
 *
 * Exit status 0 when the run itself worked (matched, wrote, read); the
 * checks of the content are the caller's. */
#define _GNU_SOURCE
#include <errno.h>
#include <inttypes.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "dds/dds.h"
#include "lps.h"
#include "ros2_msgs.h"

#define MAX_REVS 4096
#define MAX_HITS_PER_REV 64

typedef struct {
  int64_t sweep;
  int n;
  lps_msg_Hit hits[MAX_HITS_PER_REV];
} rev_t;

static rev_t revs[MAX_REVS];
static int num_revs;

static void die(const char* fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  fprintf(stderr, "lps_cyclone_client: ");
  vfprintf(stderr, fmt, ap);
  fprintf(stderr, "\n");
  va_end(ap);
  exit(2);
}

static int64_t now_rt(void) {
  struct timespec ts;
  clock_gettime(CLOCK_REALTIME, &ts);
  return (int64_t)ts.tv_sec * 1000000000 + ts.tv_nsec;
}

static void sleep_until_rt(int64_t t) {
  struct timespec ts = {.tv_sec = t / 1000000000, .tv_nsec = t % 1000000000};
  while (clock_nanosleep(CLOCK_REALTIME, TIMER_ABSTIME, &ts, NULL) == EINTR) {
  }
}

static void load_timing(const char* path, int tx) {
  FILE* f = fopen(path, "r");
  if (!f) die("cannot open %s", path);
  char line[512];
  if (!fgets(line, sizeof line, f)) die("%s: empty", path);
  while (fgets(line, sizeof line, f)) {
    int id, rid;
    long long sweep, t0, t1, t2;
    if (sscanf(line, "%d,%lld,%d,%lld,%lld,%lld", &id, &sweep, &rid, &t0, &t1, &t2) != 6) die("%s: bad row: %s", path, line);
    if (id != tx) continue;
    if (num_revs == 0 || revs[num_revs - 1].sweep != sweep) {
      if (num_revs == MAX_REVS) die("%s: more than %d revolutions", path, MAX_REVS);
      revs[num_revs].sweep = sweep;
      revs[num_revs].n = 0;
      ++num_revs;
    }
    rev_t* r = &revs[num_revs - 1];
    if (r->n == MAX_HITS_PER_REV) die("%s: too many hits in sweep %lld", path, sweep);
    r->hits[r->n++] = (lps_msg_Hit){.receiver_id = rid, .t0 = t0, .t1 = t1, .t2 = t2};
  }
  fclose(f);
  if (num_revs < 2) die("%s: fewer than 2 revolutions of transmitter %d", path, tx);
}

static dds_entity_t topic(dds_entity_t pp, const dds_topic_descriptor_t* d, const char* name) {
  dds_entity_t t = dds_create_topic(pp, d, name, NULL, NULL);
  if (t < 0) die("dds_create_topic(%s): %s", name, dds_strretcode(-t));
  return t;
}

static dds_entity_t reader(dds_entity_t pp, dds_entity_t t, bool reliable, int depth, bool transient_local) {
  dds_qos_t* q = dds_create_qos();
  dds_qset_reliability(q, reliable ? DDS_RELIABILITY_RELIABLE : DDS_RELIABILITY_BEST_EFFORT, DDS_SECS(1));
  if (depth > 0)
    dds_qset_history(q, DDS_HISTORY_KEEP_LAST, depth);
  else
    dds_qset_history(q, DDS_HISTORY_KEEP_ALL, 0);
  dds_qset_durability(q, transient_local ? DDS_DURABILITY_TRANSIENT_LOCAL : DDS_DURABILITY_VOLATILE);
  dds_entity_t r = dds_create_reader(pp, t, q, NULL);
  dds_delete_qos(q);
  if (r < 0) die("dds_create_reader: %s", dds_strretcode(-r));
  return r;
}

static bool reader_matched(dds_entity_t r) {
  dds_subscription_matched_status_t s;
  return dds_get_subscription_matched_status(r, &s) == DDS_RETCODE_OK && s.current_count > 0;
}
static bool writer_matched(dds_entity_t w) {
  dds_publication_matched_status_t s;
  return dds_get_publication_matched_status(w, &s) == DDS_RETCODE_OK && s.current_count > 0;
}

static int64_t stamp_ns(const builtin_interfaces_msg_dds__Time_* t) {
  return (int64_t)t->sec * 1000000000 + (int64_t)t->nanosec;
}

static void print_cov(FILE* f, const double* c) {
  for (int i = 0; i < 36; ++i) fprintf(f, ",%.17g", c[i]);
}

#define TAKE_ALL(rd, TYPE, BODY)                                              \
  do {                                                                        \
    void* ptrs_[64];                                                          \
    dds_sample_info_t infos_[64];                                             \
    for (;;) {                                                                \
      ptrs_[0] = NULL;                                                        \
      dds_return_t n_ = dds_take((rd), ptrs_, infos_, 64, 64);                \
      if (n_ <= 0) break;                                                     \
      for (int i_ = 0; i_ < n_; ++i_) {                                       \
        if (!infos_[i_].valid_data) continue;                                 \
        const TYPE* m = (const TYPE*)ptrs_[i_];                               \
        BODY;                                                                 \
      }                                                                       \
      dds_return_loan((rd), ptrs_, n_);                                       \
    }                                                                         \
  } while (0)

typedef struct {
  dds_entity_t native, ros_default, ros_sensor, twist, tf;
  FILE *f_native, *f_ros, *f_sensor, *f_twist, *f_tf;
} readers_t;

static void drain(readers_t* R) {
  TAKE_ALL(R->native, lps_msg_Pose, {
    fprintf(R->f_native, "%d,%" PRId64 ",%d,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g", m->transmitter_id, m->sweep,
            (int)m->status, m->position.x, m->position.y, m->position.z, m->orientation.w, m->orientation.x,
            m->orientation.y, m->orientation.z);
    print_cov(R->f_native, m->covariance);
    fprintf(R->f_native, ",%" PRId64 ",%" PRId64 "\n", m->t0_ns, m->stamp_ns);
  });
  TAKE_ALL(R->ros_default, geometry_msgs_msg_dds__PoseWithCovarianceStamped_, {
    const geometry_msgs_msg_dds__Pose_* p = &m->pose.pose;
    fprintf(R->f_ros, "%" PRId32 ",%" PRIu32 ",%" PRId64 ",%s,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g",
            m->header.stamp.sec, m->header.stamp.nanosec, stamp_ns(&m->header.stamp), m->header.frame_id,
            p->position.x, p->position.y, p->position.z, p->orientation.x, p->orientation.y, p->orientation.z,
            p->orientation.w);
    print_cov(R->f_ros, m->pose.covariance);
    fprintf(R->f_ros, "\n");
  });
  TAKE_ALL(R->ros_sensor, geometry_msgs_msg_dds__PoseWithCovarianceStamped_, {
    fprintf(R->f_sensor, "%" PRId64 ",%.17g\n", stamp_ns(&m->header.stamp), m->pose.pose.position.x);
  });
  TAKE_ALL(R->twist, geometry_msgs_msg_dds__TwistWithCovarianceStamped_, {
    const geometry_msgs_msg_dds__Twist_* t = &m->twist.twist;
    fprintf(R->f_twist, "%" PRId64 ",%s,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g", stamp_ns(&m->header.stamp),
            m->header.frame_id, t->linear.x, t->linear.y, t->linear.z, t->angular.x, t->angular.y, t->angular.z);
    print_cov(R->f_twist, m->twist.covariance);
    fprintf(R->f_twist, "\n");
  });
  if (R->tf > 0)
    TAKE_ALL(R->tf, tf2_msgs_msg_dds__TFMessage_, {
      for (uint32_t k = 0; k < m->transforms._length; ++k) {
        const geometry_msgs_msg_dds__TransformStamped_* t = &m->transforms._buffer[k];
        fprintf(R->f_tf, "%" PRId64 ",%s,%s,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g\n", stamp_ns(&t->header.stamp),
                t->header.frame_id, t->child_frame_id, t->transform.translation.x, t->transform.translation.y,
                t->transform.translation.z, t->transform.rotation.x, t->transform.rotation.y, t->transform.rotation.z,
                t->transform.rotation.w);
      }
    });
}

static FILE* out_file(const char* dir, const char* name, const char* header) {
  char p[1024];
  snprintf(p, sizeof p, "%s/%s", dir, name);
  FILE* f = fopen(p, "w");
  if (!f) die("cannot write %s", p);
  if (header) fprintf(f, "%s\n", header);
  return f;
}

/* Publishes every revolution, hub time shifted onto CLOCK_REALTIME, each at
 * the end of its revolution (the next strobe), like a hub would. */
static void publish_all(dds_entity_t w, FILE* published, int tx, readers_t* R) {
  const int64_t shift = now_rt() + 100000000 - revs[0].hits[0].t0;
  lps_msg_Timing m;
  memset(&m, 0, sizeof m);
  m.transmitter_id = tx;
  for (int k = 0; k < num_revs; ++k) {
    rev_t* r = &revs[k];
    const int64_t t0 = r->hits[0].t0 + shift;
    const int64_t end = k + 1 < num_revs ? revs[k + 1].hits[0].t0 + shift : t0 + 33333333;
    lps_msg_Hit hits[MAX_HITS_PER_REV];
    for (int i = 0; i < r->n; ++i) {
      hits[i] = r->hits[i];
      hits[i].t0 += shift;
      hits[i].t1 += shift;
      hits[i].t2 += shift;
      if (published)
        fprintf(published, "%d,%" PRId64 ",%d,%" PRId64 ",%" PRId64 ",%" PRId64 "\n", tx, r->sweep, hits[i].receiver_id,
                hits[i].t0, hits[i].t1, hits[i].t2);
    }
    sleep_until_rt(end);
    m.sweep = r->sweep;
    m.source_stamp_ns = now_rt();
    m.hits._length = m.hits._maximum = (uint32_t)r->n;
    m.hits._buffer = hits;
    m.hits._release = false;
    dds_return_t rc = dds_write(w, &m);
    if (rc != DDS_RETCODE_OK) die("dds_write: %s", dds_strretcode(-rc));
    if (R) drain(R);
  }
}

int main(int argc, char** argv) {
  if (argc < 2) die("usage: lps_cyclone_client drive|xcdr2 --domain D --timing CSV --tx ID --out DIR [--ns /lps] [--tf]");
  const char* mode = argv[1];
  int domain = -1, tx = 1;
  const char *timing = NULL, *out = NULL, *ns = "/lps";
  bool tf = false;
  for (int i = 2; i < argc; ++i) {
    if (!strcmp(argv[i], "--domain") && i + 1 < argc) domain = atoi(argv[++i]);
    else if (!strcmp(argv[i], "--timing") && i + 1 < argc) timing = argv[++i];
    else if (!strcmp(argv[i], "--tx") && i + 1 < argc) tx = atoi(argv[++i]);
    else if (!strcmp(argv[i], "--out") && i + 1 < argc) out = argv[++i];
    else if (!strcmp(argv[i], "--ns") && i + 1 < argc) ns = argv[++i];
    else if (!strcmp(argv[i], "--tf")) tf = true;
    else die("unknown argument %s", argv[i]);
  }
  if (domain < 0 || !timing || !out) die("--domain, --timing and --out are required");
  load_timing(timing, tx);

  dds_entity_t pp = dds_create_participant((dds_domainid_t)domain, NULL, NULL);
  if (pp < 0) die("dds_create_participant: %s", dds_strretcode(-pp));
  dds_entity_t t_timing = topic(pp, &lps_msg_Timing_desc, "lps/timing");

  if (!strcmp(mode, "xcdr2")) {
    dds_qos_t* q = dds_create_qos();
    dds_data_representation_id_t rep[] = {DDS_DATA_REPRESENTATION_XCDR2};
    dds_qset_data_representation(q, 1, rep);
    dds_entity_t w = dds_create_writer(pp, t_timing, q, NULL);
    dds_delete_qos(q);
    if (w < 0) die("dds_create_writer (XCDR2): %s", dds_strretcode(-w));
    dds_entity_t health = reader(pp, topic(pp, &lps_msg_Health_desc, "lps/health"), true, 1, true);
    for (int i = 0; i < 500 && !reader_matched(health); ++i) dds_sleepfor(DDS_MSECS(10));
    if (!reader_matched(health)) die("no lps/health writer matched in 5 s: is lps_node running on domain %d?", domain);
    if (num_revs > 90) num_revs = 90; /* 3 s */
    publish_all(w, NULL, tx, NULL);
    dds_sleepfor(DDS_MSECS(1500)); /* a health period and more */
    dds_offered_incompatible_qos_status_t oi;
    dds_get_offered_incompatible_qos_status(w, &oi);
    dds_publication_matched_status_t pm;
    dds_get_publication_matched_status(w, &pm);
    FILE* f = out_file(out, "health.txt", NULL);
    fprintf(f, "writer_matched %" PRIu32 "\nwriter_offered_incompatible %" PRIu32 "\nwriter_last_policy_id %" PRIu32 "\n",
            pm.current_count, oi.total_count, oi.last_policy_id);
    int got = 0;
    TAKE_ALL(health, lps_msg_Health, {
      got = 1;
      fprintf(f, "samples_in %" PRIu64 "\nincompatible_qos %" PRIu64 "\nincompatible_qos_data_representation %" PRIu64
                 "\nlast_incompatible_qos %s\nrejected_encoding %" PRIu64 "\nsilent_timing_writers %" PRId32 "\n",
              m->samples_in, m->incompatible_qos, m->incompatible_qos_data_representation, m->last_incompatible_qos,
              m->rejected_encoding, m->silent_timing_writers);
    });
    fclose(f);
    dds_delete(pp);
    if (!got) die("no lps/health sample received");
    return 0;
  }
  if (strcmp(mode, "drive")) die("unknown mode %s", mode);

  /* The hub: default QoS, as a new user writes it. */
  dds_entity_t w = dds_create_writer(pp, t_timing, NULL, NULL);
  if (w < 0) die("dds_create_writer: %s", dds_strretcode(-w));
  char name[512];
  readers_t R = {0};
  R.native = reader(pp, topic(pp, &lps_msg_Pose_desc, "lps/pose"), true, 0, false);
  /* rmw_cyclonedds: DDS topic "rt" + the ROS topic, type pkg::msg::dds_::Name_. */
  snprintf(name, sizeof name, "rt%s/tx%d/pose", strcmp(ns, "/") ? ns : "", tx);
  dds_entity_t t_pose = topic(pp, &geometry_msgs_msg_dds__PoseWithCovarianceStamped__desc, name);
  R.ros_default = reader(pp, t_pose, true, 10, false); /* rclcpp default: reliable, volatile, keep last 10 */
  R.ros_sensor = reader(pp, t_pose, false, 5, false);  /* rclcpp SensorDataQoS: best effort, keep last 5 */
  snprintf(name, sizeof name, "rt%s/tx%d/twist", strcmp(ns, "/") ? ns : "", tx);
  R.twist = reader(pp, topic(pp, &geometry_msgs_msg_dds__TwistWithCovarianceStamped__desc, name), true, 10, false);
  if (tf) R.tf = reader(pp, topic(pp, &tf2_msgs_msg_dds__TFMessage__desc, "rt/tf"), true, 100, false);

  for (int i = 0; i < 1000; ++i) {
    if (writer_matched(w) && reader_matched(R.native) && reader_matched(R.ros_default) && reader_matched(R.ros_sensor) &&
        reader_matched(R.twist) && (!tf || reader_matched(R.tf)))
      break;
    dds_sleepfor(DDS_MSECS(10));
  }
  printf("matched: timing writer %d, lps/pose %d, ROS pose default %d, sensor-data %d, twist %d, tf %d\n",
         writer_matched(w), reader_matched(R.native), reader_matched(R.ros_default), reader_matched(R.ros_sensor),
         reader_matched(R.twist), tf ? reader_matched(R.tf) : -1);
  if (!writer_matched(w) || !reader_matched(R.native) || !reader_matched(R.ros_default) || !reader_matched(R.ros_sensor) ||
      !reader_matched(R.twist) || (tf && !reader_matched(R.tf)))
    die("not every endpoint matched within 10 s");
  dds_sleepfor(DDS_MSECS(500)); /* the node's best-effort reader matches us too */

  R.f_native = out_file(out, "native.csv", NULL);
  R.f_ros = out_file(out, "ros_pose.csv", NULL);
  R.f_sensor = out_file(out, "ros_sensor.csv", NULL);
  R.f_twist = out_file(out, "ros_twist.csv", NULL);
  R.f_tf = out_file(out, "ros_tf.csv", NULL);
  FILE* published = out_file(out, "published.csv", "transmitter_id,sweep,receiver_id,t0_ns,t1_ns,t2_ns");
  publish_all(w, published, tx, &R);
  fclose(published);
  for (int i = 0; i < 100; ++i) {
    dds_sleepfor(DDS_MSECS(10));
    drain(&R);
  }
  fclose(R.f_native);
  fclose(R.f_ros);
  fclose(R.f_sensor);
  fclose(R.f_twist);
  fclose(R.f_tf);
  printf("published %d revolutions\n", num_revs);
  dds_delete(pp);
  return 0;
}
