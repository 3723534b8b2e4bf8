#include "core/time.hpp"

#include <gtest/gtest.h>

namespace moura {
namespace {

TEST(Time, Iso8601RoundTrips) {
  const auto t = parse_iso8601("2013-02-21T12:34:56.789Z");
  ASSERT_TRUE(t);
  EXPECT_EQ(format_iso8601(*t), "2013-02-21T12:34:56.789Z");
  EXPECT_EQ(format_iso8601(*parse_iso8601("1970-01-01T00:00:00Z")), "1970-01-01T00:00:00Z");
  EXPECT_EQ(*parse_iso8601("1970-01-01T00:00:01Z"), kNsPerSecond);
  EXPECT_EQ(format_iso8601(*parse_iso8601("1969-12-31T23:59:59.5Z")), "1969-12-31T23:59:59.500Z");
  EXPECT_EQ(*parse_iso8601("2013-02-21 00:00:00"), *parse_iso8601("2013-02-21T00:00:00Z"));
  EXPECT_EQ(*parse_iso8601("2013-02-21T24:00:00Z"), *parse_iso8601("2013-02-22T00:00:00Z"));
}

TEST(Time, RejectsWhatIsNotATime) {
  EXPECT_FALSE(parse_iso8601("2013-02-30T00:00:00Z"));
  EXPECT_FALSE(parse_iso8601("2013-02-21T00:60:00Z"));
  EXPECT_FALSE(parse_iso8601("2013-02-21T00:00:00Zjunk"));
  EXPECT_FALSE(parse_iso8601("2013-02-21"));
  EXPECT_FALSE(parse_iso8601("2013-02-21T24:00:01Z"));
  EXPECT_FALSE(parse_iso8601("4030-01-01T00:00:00Z"));  // beyond int64 nanoseconds
}

TEST(Time, DayOfYear) {
  EXPECT_EQ(day_of_year({2003, 10, 29}), 302u);
  EXPECT_EQ(day_of_year({2020, 12, 31}), 366u);
  EXPECT_EQ(day_of_year({2021, 12, 31}), 365u);
}

}  // namespace
}  // namespace moura
