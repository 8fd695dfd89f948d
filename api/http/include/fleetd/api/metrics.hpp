// A small Prometheus registry (text exposition format 0.0.4): counters, gauges and histograms with labels,
// plus gauges read at scrape time. One mutex; observations are a map lookup and a few adds.
#pragma once

#include <functional>
#include <map>
#include <mutex>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace fleetd::api {

using Labels = std::vector<std::pair<std::string, std::string>>;

class Metrics {
  struct Series;
  struct Family;

 public:
  enum class Kind { counter, gauge, histogram };
  /// One series, found once and updated often (the per-request counters): add and observe through it skip
  /// rendering the labels and the two look-ups. Valid as long as the Metrics; default-constructed, it does
  /// nothing.
  class SeriesRef {
   public:
    SeriesRef() = default;
    void add(double v = 1) const;
    void observe(double v) const;

   private:
    friend class Metrics;
    SeriesRef(Metrics* m, Family* f, Series* s) : m_(m), f_(f), s_(s) {}
    Metrics* m_ = nullptr;
    Family* f_ = nullptr;
    Series* s_ = nullptr;
  };
  /// The series `name{labels}` of a family of `kind` (created if new).
  [[nodiscard]] SeriesRef series(const std::string& name, Kind kind, const Labels& labels);
  void describe(const std::string& name, Kind kind, std::string help, std::vector<double> buckets = {});
  void add(const std::string& name, const Labels& labels = {}, double v = 1);
  void set(const std::string& name, const Labels& labels, double v);
  void observe(const std::string& name, const Labels& labels, double v);
  /// A gauge whose value is read when /metrics is scraped (queue depth, connected robots).
  void gauge_fn(const std::string& name, std::string help, std::function<double()> read);

  [[nodiscard]] std::string render() const;
  /// The current value of a counter or gauge (tests, /healthz); 0 when absent.
  [[nodiscard]] double value(const std::string& name, const Labels& labels = {}) const;
  /// Observation count of a histogram series.
  [[nodiscard]] std::uint64_t count(const std::string& name, const Labels& labels = {}) const;

  static std::vector<double> latency_buckets();  // seconds, 100 us .. 10 s

 private:
  struct Series {
    double value = 0;
    std::vector<std::uint64_t> buckets;
    double sum = 0;
    std::uint64_t count = 0;
  };
  struct Family {
    Kind kind = Kind::counter;
    std::string help;
    std::vector<double> bounds;
    std::map<std::string, Series> series;  // key: rendered label set
    std::function<double()> read;
  };
  Family& family(const std::string& name, Kind kind);
  static std::string key(const Labels& labels);
  mutable std::mutex mu_;
  std::map<std::string, Family> families_;
};

}  // namespace fleetd::api
