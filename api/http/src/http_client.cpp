#include <fleetd/api/http_client.hpp>

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

#include <condition_variable>
#include <deque>
#include <future>
#include <optional>
#include <mutex>
#include <stdexcept>
#include <thread>

namespace fleetd::api {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;

std::string ClientResponse::header(const std::string& lower_name) const {
  auto it = headers.find(lower_name);
  return it == headers.end() ? std::string{} : it->second;
}

namespace {
std::string lower(std::string_view s) {
  std::string out(s);
  for (auto& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

/// Runs one async operation on `ioc` for at most `timeout`; closes the stream on timeout.
template <class Start>
beast::error_code run_bounded(net::io_context& ioc, beast::tcp_stream& stream, std::chrono::milliseconds timeout,
                              Start start) {
  beast::error_code result = net::error::would_block;
  stream.expires_after(timeout);
  start([&](beast::error_code ec, std::size_t = 0) { result = ec; });
  ioc.restart();
  ioc.run();
  return result;
}
}  // namespace

// ---------------------------------------------------------------- HTTP
struct HttpClient::Impl {
  net::io_context ioc;
  beast::tcp_stream stream{ioc};
  beast::flat_buffer buffer;
  std::chrono::milliseconds timeout;
  std::string host;
  std::map<std::string, std::string> headers;  // sent with every request

  /// A server may answer before it has read the whole request (413 for a body over its limit, 431 for huge
  /// headers) and close: the write then fails with a broken pipe or a reset, but the answer is there to read.
  ClientResponse after_write(boost::system::error_code ec) {
    if (!ec) return read_response();
    if (ec != net::error::broken_pipe && ec != net::error::connection_reset)
      throw std::runtime_error("http write: " + ec.message());
    try {
      return read_response();
    } catch (const std::exception&) {
      throw std::runtime_error("http write: " + ec.message());
    }
  }

  ClientResponse read_response() {
    http::response_parser<http::string_body> parser;
    parser.body_limit(64 * 1024 * 1024);
    auto ec = run_bounded(ioc, stream, timeout, [&](auto h) { http::async_read(stream, buffer, parser, h); });
    if (ec) throw std::runtime_error("http read: " + ec.message());
    auto res = parser.release();
    ClientResponse out;
    out.status = static_cast<int>(res.result_int());
    out.body = res.body();
    for (const auto& f : res) out.headers[lower(std::string_view(f.name_string().data(), f.name_string().size()))] = std::string(f.value());
    return out;
  }
};

HttpClient::HttpClient(const std::string& host, std::uint16_t port, std::chrono::milliseconds timeout)
    : impl_(std::make_unique<Impl>()) {
  impl_->timeout = timeout;
  impl_->host = host;
  tcp::resolver resolver(impl_->ioc);
  auto results = resolver.resolve(host, std::to_string(port));
  impl_->stream.expires_after(timeout);
  impl_->stream.connect(results);
}

HttpClient::~HttpClient() {
  beast::error_code ec;
  impl_->stream.socket().shutdown(tcp::socket::shutdown_both, ec);
}

ClientResponse HttpClient::request(const std::string& method, const std::string& target, const std::string& body,
                                   const std::string& content_type) {
  http::request<http::string_body> req{http::string_to_verb(method), target, 11};
  if (req.method() == http::verb::unknown) req.method_string(method);
  req.set(http::field::host, impl_->host);
  req.set(http::field::user_agent, "fleetd-client");
  for (const auto& [k, v] : impl_->headers) req.set(k, v);
  if (!body.empty() || method == "POST" || method == "PUT" || method == "PATCH") {
    if (!content_type.empty()) req.set(http::field::content_type, content_type);
    req.body() = body;
  }
  req.keep_alive(true);
  req.prepare_payload();
  auto ec = run_bounded(impl_->ioc, impl_->stream, impl_->timeout, [&](auto h) { http::async_write(impl_->stream, req, h); });
  return impl_->after_write(ec);
}

void HttpClient::set_header(const std::string& name, const std::string& value) {
  if (value.empty()) {
    impl_->headers.erase(name);
  } else {
    impl_->headers[name] = value;
  }
}

ClientResponse HttpClient::raw(const std::string& bytes) {
  auto ec = run_bounded(impl_->ioc, impl_->stream, impl_->timeout,
                        [&](auto h) { net::async_write(impl_->stream, net::buffer(bytes), h); });
  return impl_->after_write(ec);
}

// ---------------------------------------------------------------- WebSocket
struct WsClient::Impl : std::enable_shared_from_this<WsClient::Impl> {
  net::io_context ioc;
  websocket::stream<beast::tcp_stream> ws{net::make_strand(ioc)};
  beast::flat_buffer buffer;
  std::thread thread;
  std::mutex mu;
  std::condition_variable cv;
  std::deque<std::string> inbox;
  bool done = false;
  int close_code = 0;
  std::deque<std::pair<std::string, bool>> outbox;  // (payload, binary)
  bool writing = false;
  // keeps the I/O thread alive after the peer has closed, so send()/close() posted later still run
  std::optional<net::executor_work_guard<net::io_context::executor_type>> work;

  void do_read() {
    ws.async_read(buffer, [self = shared_from_this()](beast::error_code ec, std::size_t) {
      std::lock_guard lk(self->mu);
      if (ec) {
        self->done = true;
        if (self->ws.reason().code != websocket::close_code::none || ec == websocket::error::closed)
          self->close_code = static_cast<int>(self->ws.reason().code);
        self->cv.notify_all();
        return;
      }
      self->inbox.push_back(beast::buffers_to_string(self->buffer.data()));
      self->buffer.consume(self->buffer.size());
      self->cv.notify_all();
      net::post(self->ws.get_executor(), [self] { self->do_read(); });
    });
  }
  void do_write() {
    writing = true;
    ws.binary(outbox.front().second);
    ws.async_write(net::buffer(outbox.front().first), [self = shared_from_this()](beast::error_code ec, std::size_t) {
      self->outbox.pop_front();
      self->writing = false;
      if (!ec && !self->outbox.empty()) self->do_write();
    });
  }
};

WsClient::WsClient(const std::string& host, std::uint16_t port, const std::string& target,
                   std::chrono::milliseconds timeout, const std::map<std::string, std::string>& headers)
    : impl_(std::make_shared<Impl>()) {
  auto& im = *impl_;
  im.ws.set_option(websocket::stream_base::decorator([headers](websocket::request_type& req) {
    for (const auto& [k, v] : headers) req.set(k, v);
  }));
  tcp::resolver resolver(im.ioc);
  auto results = resolver.resolve(host, std::to_string(port));
  auto& tcp_layer = beast::get_lowest_layer(im.ws);
  tcp_layer.expires_after(timeout);
  tcp_layer.connect(results);
  websocket::response_type res;
  beast::error_code result = net::error::would_block;
  im.ws.async_handshake(res, host + ":" + std::to_string(port), target, [&](beast::error_code ec) { result = ec; });
  im.ioc.run();
  if (result) {
    if (result == websocket::error::upgrade_declined)
      throw std::runtime_error("websocket handshake: " + std::to_string(res.result_int()) + " " + res.body());
    throw std::runtime_error("websocket handshake: " + result.message());
  }
  tcp_layer.expires_never();
  im.ws.set_option(websocket::stream_base::timeout::suggested(beast::role_type::client));
  im.ioc.restart();
  im.work.emplace(im.ioc.get_executor());
  im.do_read();
  im.thread = std::thread([self = impl_] { self->ioc.run(); });
}

WsClient::~WsClient() {
  auto& im = *impl_;
  {
    std::unique_lock lk(im.mu);
    if (!im.done) {
      lk.unlock();
      close();
    }
  }
  net::post(im.ws.get_executor(), [self = impl_] {
    beast::error_code ec;
    beast::get_lowest_layer(self->ws).socket().close(ec);
    self->work.reset();
  });
  if (im.thread.joinable()) im.thread.join();
}

void WsClient::send(const std::string& text) {
  net::post(impl_->ws.get_executor(), [self = impl_, text] {
    self->outbox.emplace_back(text, false);
    if (!self->writing) self->do_write();
  });
}

void WsClient::send_binary(const std::string& bytes) {
  net::post(impl_->ws.get_executor(), [self = impl_, bytes] {
    self->outbox.emplace_back(bytes, true);
    if (!self->writing) self->do_write();
  });
}

std::optional<std::string> WsClient::receive(std::chrono::milliseconds timeout) {
  std::unique_lock lk(impl_->mu);
  impl_->cv.wait_for(lk, timeout, [&] { return !impl_->inbox.empty() || impl_->done; });
  if (impl_->inbox.empty()) return std::nullopt;
  auto m = std::move(impl_->inbox.front());
  impl_->inbox.pop_front();
  return m;
}

void WsClient::close() {
  auto p = std::make_shared<std::promise<void>>();
  auto f = p->get_future();
  net::post(impl_->ws.get_executor(), [self = impl_, p] {
    auto finish = [self, p](beast::error_code) { p->set_value(); };
    if (self->writing || !self->ws.is_open()) {
      p->set_value();
      return;
    }
    self->ws.async_close(websocket::close_code::normal, finish);
  });
  f.wait_for(std::chrono::seconds(5));
  std::unique_lock lk(impl_->mu);
  impl_->cv.wait_for(lk, std::chrono::seconds(5), [&] { return impl_->done; });
}

bool WsClient::closed() const {
  std::lock_guard lk(impl_->mu);
  return impl_->done;
}

int WsClient::close_code() const {
  std::lock_guard lk(impl_->mu);
  return impl_->close_code;
}

}  // namespace fleetd::api
