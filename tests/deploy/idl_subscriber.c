/* A monitoring client that knows nothing of moura but its installed IDL: built by the test from
 * <prefix>/share/moura/idl/moura.idl with idlc and Cyclone DDS's C API, as any vendor's client would
 * be. It reads CalibratedSample on a domain and prints one line per sample: station, time, seq, B1.
 * usage: idl_subscriber DOMAIN COUNT SECONDS */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "dds/dds.h"
#include "moura.h"

int main(int argc, char** argv) {
  if (argc != 4) return 2;
  const dds_domainid_t domain = (dds_domainid_t)atoi(argv[1]);
  const int count = atoi(argv[2]);
  const int seconds = atoi(argv[3]);
  const dds_entity_t p = dds_create_participant(domain, NULL, NULL);
  if (p < 0) return 1;
  const dds_entity_t t = dds_create_topic(p, &moura_CalibratedSample_desc, "CalibratedSample", NULL, NULL);
  dds_qos_t* q = dds_create_qos();
  dds_qset_reliability(q, DDS_RELIABILITY_RELIABLE, DDS_SECS(1));
  dds_qset_history(q, DDS_HISTORY_KEEP_LAST, 64);
  const dds_entity_t r = dds_create_reader(p, t, q, NULL);
  dds_delete_qos(q);
  if (t < 0 || r < 0) return 1;
  int got = 0;
  for (int i = 0; i < seconds * 50 && got < count; ++i) {
    void* buf[16] = {0};
    dds_sample_info_t info[16];
    const dds_return_t n = dds_take(r, buf, info, 16, 16);
    for (dds_return_t k = 0; k < n && got < count; ++k) {
      if (!info[k].valid_data) continue;
      const moura_CalibratedSample* s = buf[k];
      printf("%s %lld %u %.3f %.3f %.3f\n", s->station, (long long)s->time_ns, s->seq, s->b1[0], s->b1[1], s->b1[2]);
      ++got;
    }
    if (n > 0) dds_return_loan(r, buf, n);
    dds_sleepfor(DDS_MSECS(20));
  }
  dds_delete(p);
  return got >= count ? 0 : 1;
}
