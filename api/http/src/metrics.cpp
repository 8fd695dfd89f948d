#include <fleetd/api/metrics.hpp>

#include <algorithm>

#include <cmath>
#include <cstdio>
#include <sstream>

namespace fleetd::api {

namespace {
std::string escape(std::string_view v) {
  std::string out;
  for (char c : v) {
    if (c == '\\' || c == '"') out.push_back('\\');
    if (c == '\n') {
      out += "\\n";
      continue;
    }
    out.push_back(c);
  }
  return out;
}
std::string number(double v) {
  if (std::isinf(v)) return v > 0 ? "+Inf" : "-Inf";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.9g", v);
  return buf;
}
std::string with_label(const std::string& key, const std::string& extra) {
  if (key.empty()) return "{" + extra + "}";
  return "{" + key.substr(1, key.size() - 2) + "," + extra + "}";
}
}  // namespace

std::vector<double> Metrics::latency_buckets() {
  return {0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10};
}

std::string Metrics::key(const Labels& labels) {
  if (labels.empty()) return {};
  std::string k = "{";
  for (std::size_t i = 0; i < labels.size(); ++i) {
    if (i) k += ",";
    k += labels[i].first + "=\"" + escape(labels[i].second) + "\"";
  }
  return k + "}";
}

void Metrics::describe(const std::string& name, Kind kind, std::string help, std::vector<double> buckets) {
  std::lock_guard lk(mu_);
  auto& f = families_[name];
  f.kind = kind;
  f.help = std::move(help);
  if (kind == Kind::histogram) f.bounds = buckets.empty() ? latency_buckets() : std::move(buckets);
}

Metrics::Family& Metrics::family(const std::string& name, Kind kind) {
  auto [it, fresh] = families_.try_emplace(name);
  if (fresh) {
    it->second.kind = kind;
    if (kind == Kind::histogram) it->second.bounds = latency_buckets();
  }
  return it->second;
}

void Metrics::add(const std::string& name, const Labels& labels, double v) {
  std::lock_guard lk(mu_);
  family(name, Kind::counter).series[key(labels)].value += v;
}

Metrics::SeriesRef Metrics::series(const std::string& name, Kind kind, const Labels& labels) {
  std::lock_guard lk(mu_);
  auto& f = family(name, kind);
  auto& s = f.series[key(labels)];  // std::map: the node stays where it is as others are added
  if (kind == Kind::histogram && s.buckets.empty()) s.buckets.assign(f.bounds.size(), 0);
  return {this, &f, &s};
}

void Metrics::SeriesRef::add(double v) const {
  if (m_ == nullptr) return;
  std::lock_guard lk(m_->mu_);
  s_->value += v;
}

void Metrics::SeriesRef::observe(double v) const {
  if (m_ == nullptr) return;
  std::lock_guard lk(m_->mu_);
  for (std::size_t i = 0; i < std::min(f_->bounds.size(), s_->buckets.size()); ++i)
    if (v <= f_->bounds[i]) ++s_->buckets[i];
  s_->sum += v;
  ++s_->count;
}

void Metrics::set(const std::string& name, const Labels& labels, double v) {
  std::lock_guard lk(mu_);
  family(name, Kind::gauge).series[key(labels)].value = v;
}

void Metrics::observe(const std::string& name, const Labels& labels, double v) {
  std::lock_guard lk(mu_);
  auto& f = family(name, Kind::histogram);
  auto& s = f.series[key(labels)];
  if (s.buckets.empty()) s.buckets.assign(f.bounds.size(), 0);
  for (std::size_t i = 0; i < f.bounds.size(); ++i)
    if (v <= f.bounds[i]) ++s.buckets[i];
  s.sum += v;
  ++s.count;
}

void Metrics::gauge_fn(const std::string& name, std::string help, std::function<double()> read) {
  std::lock_guard lk(mu_);
  auto& f = families_[name];
  f.kind = Kind::gauge;
  f.help = std::move(help);
  f.read = std::move(read);
}

double Metrics::value(const std::string& name, const Labels& labels) const {
  std::function<double()> read;
  {
    std::lock_guard lk(mu_);
    auto it = families_.find(name);
    if (it == families_.end()) return 0;
    if (!it->second.read) {
      auto s = it->second.series.find(key(labels));
      return s == it->second.series.end() ? 0 : s->second.value;
    }
    read = it->second.read;
  }
  return read();
}

std::uint64_t Metrics::count(const std::string& name, const Labels& labels) const {
  std::lock_guard lk(mu_);
  auto it = families_.find(name);
  if (it == families_.end()) return 0;
  auto s = it->second.series.find(key(labels));
  return s == it->second.series.end() ? 0 : s->second.count;
}

std::string Metrics::render() const {
  // scrape-time gauges are read outside the lock: they may take other locks of their own
  std::vector<std::pair<std::string, std::function<double()>>> reads;
  std::ostringstream out;
  {
    std::lock_guard lk(mu_);
    for (const auto& [name, f] : families_) {
      if (f.read) {
        reads.emplace_back(name, f.read);
        continue;
      }
      const char* type = f.kind == Kind::counter ? "counter" : f.kind == Kind::gauge ? "gauge" : "histogram";
      if (!f.help.empty()) out << "# HELP " << name << ' ' << f.help << '\n';
      out << "# TYPE " << name << ' ' << type << '\n';
      for (const auto& [k, s] : f.series) {
        if (f.kind != Kind::histogram) {
          out << name << k << ' ' << number(s.value) << '\n';
          continue;
        }
        for (std::size_t i = 0; i < f.bounds.size(); ++i)
          out << name << "_bucket" << with_label(k, "le=\"" + number(f.bounds[i]) + "\"") << ' '
              << (i < s.buckets.size() ? s.buckets[i] : 0) << '\n';
        out << name << "_bucket" << with_label(k, "le=\"+Inf\"") << ' ' << s.count << '\n';
        out << name << "_sum" << k << ' ' << number(s.sum) << '\n';
        out << name << "_count" << k << ' ' << s.count << '\n';
      }
    }
  }
  for (const auto& [name, read] : reads) {
    std::string help;
    {
      std::lock_guard lk(mu_);
      help = families_.at(name).help;
    }
    out << "# HELP " << name << ' ' << help << '\n'
        << "# TYPE " << name << " gauge\n"
        << name << ' ' << number(read()) << '\n';
  }
  return out.str();
}

}  // namespace fleetd::api
