// The store's content in a fixed order, for telling two stores apart (`moura store dump`, `moura store
// compare`; docs/reprocess.md, "Equality"): every table of schema kSchemaVersion, its rows in primary-key
// order, each value with its SQLite type and its exact bytes (a REAL to the bit). A table that this code
// does not know is an error, so that a new one cannot be left out of a comparison unseen.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace moura {

struct StoreValue {
  int type = 0;       // SQLITE_INTEGER, SQLITE_FLOAT, SQLITE_TEXT, SQLITE_BLOB or SQLITE_NULL
  std::string bytes;  // integer: decimal; float: the IEEE 754 bits in hex; text and blob: as stored
  bool operator==(const StoreValue&) const = default;
  std::string text() const;  // for people: numbers as numbers, short text quoted, long values as size and CRC
};

struct StoreTable {
  const char* name;
  int key_columns;  // the primary key: the first columns
};
// The tables compared, in the order compared.
const std::vector<StoreTable>& store_tables();

// Each row of every table in order: `row(table, columns, values)`; false from it stops. False with `error`
// when the store cannot be read or holds a table not in store_tables().
bool for_each_store_row(const std::string& path,
                        const std::function<bool(const StoreTable&, const std::vector<std::string>& columns,
                                                 const std::vector<StoreValue>& values)>& row,
                        std::string& error);

// The first difference of two stores ("" when equal), and what was compared. False with `error` when one
// cannot be read.
struct StoreComparison {
  std::string difference;
  std::uint64_t rows = 0;
  int tables = 0;
};
bool compare_stores(const std::string& a, const std::string& b, StoreComparison& out, std::string& error);

// The first difference of two folders' trees of files (names and bytes; "" when equal), and the files
// compared.
std::string compare_trees(const std::string& a, const std::string& b, std::uint64_t& files);

}  // namespace moura
