// CalibratedSample.seq continuity as a client counts it (service/dds/seq_watch.hpp).
#include "service/dds/seq_watch.hpp"

#include <gtest/gtest.h>

namespace moura::dds {
namespace {

TEST(SeqWatch, CountsTheSeqsSkippedPerStation) {
  SeqWatch w;
  EXPECT_EQ(w.see("A", 10).missing, 0u);  // the first one seen: nothing known before it
  EXPECT_EQ(w.see("A", 11).missing, 0u);
  EXPECT_EQ(w.see("B", 500).missing, 0u);  // another station has a counter of its own
  const SeqWatch::Step s = w.see("A", 15);
  EXPECT_EQ(s.missing, 3u);
  EXPECT_EQ(s.previous, 11u);
  EXPECT_FALSE(s.back);
  EXPECT_EQ(w.see("B", 502).missing, 1u);
  const auto c = w.counts();
  ASSERT_EQ(c.size(), 2u);
  EXPECT_EQ(c.at("A").received, 3u);
  EXPECT_EQ(c.at("A").missing, 3u);
  EXPECT_EQ(c.at("A").gaps, 1u);
  EXPECT_EQ(c.at("B").received, 2u);
  EXPECT_EQ(c.at("B").missing, 1u);
}

TEST(SeqWatch, TheCounterWrapsAndARestartIsNotAGap) {
  SeqWatch w;
  w.see("A", 0xFFFFFFFEu);
  EXPECT_EQ(w.see("A", 0xFFFFFFFFu).missing, 0u);
  EXPECT_EQ(w.see("A", 0u).missing, 0u);       // wrapped: continuous
  EXPECT_EQ(w.see("A", 2u).missing, 1u);       // 1 skipped, across nothing odd
  const SeqWatch::Step back = w.see("A", 0u);  // the instrument restarted its counter
  EXPECT_TRUE(back.back);
  EXPECT_EQ(back.missing, 0u);
  EXPECT_TRUE(w.see("A", 0u).back);       // the same seq again
  EXPECT_EQ(w.see("A", 1u).missing, 0u);  // continuity from the new start
  const auto c = w.counts().at("A");
  EXPECT_EQ(c.received, 7u);
  EXPECT_EQ(c.missing, 1u);
  EXPECT_EQ(c.gaps, 1u);
  EXPECT_EQ(c.backs, 2u);
}

}  // namespace
}  // namespace moura::dds
