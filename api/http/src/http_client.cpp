#include <fleetd/api/http_client.hpp>

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/ip/address.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/ssl/context.hpp>
#include <boost/asio/ssl/host_name_verification.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>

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
using TlsStream = beast::ssl_stream<beast::tcp_stream>;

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

/// The client side of TLS: TLS 1.2 or later, the peer checked against the CA file (or the system's CAs) and
/// the host name, unless insecure.
net::ssl::context client_context(const ClientTls& tls, const std::string& host) {
  net::ssl::context ctx(net::ssl::context::tls_client);
  ctx.set_options(net::ssl::context::default_workarounds | net::ssl::context::no_sslv2 | net::ssl::context::no_sslv3 |
                  net::ssl::context::no_tlsv1 | net::ssl::context::no_tlsv1_1);
  if (tls.insecure) {
    ctx.set_verify_mode(net::ssl::verify_none);
    return ctx;
  }
  beast::error_code ec;
  if (tls.ca_file.empty()) {
    ctx.set_default_verify_paths(ec);
  } else {
    ctx.load_verify_file(tls.ca_file, ec);
  }
  if (ec) throw std::runtime_error("tls: cannot read the CA file '" + tls.ca_file + "': " + ec.message());
  ctx.set_verify_mode(net::ssl::verify_peer);
  ctx.set_verify_callback(net::ssl::host_name_verification(host));
  return ctx;
}

/// SNI for a host name (not for an address: RFC 6066 forbids it).
void set_sni(TlsStream& s, const std::string& host) {
  beast::error_code ec;
  (void)net::ip::make_address(host, ec);
  if (ec) SSL_set_tlsext_host_name(s.native_handle(), host.c_str());
}

std::string tls_error(const std::string& what, const beast::error_code& ec) {
  // OpenSSL's reason ("certificate verify failed", "wrong version number") says more than the category
  return what + ": " + ec.message();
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
  std::optional<net::ssl::context> ctx;
  beast::tcp_stream plain{ioc};
  std::optional<TlsStream> tls;  // with TLS: over a stream of its own (plain is unused)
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

  beast::tcp_stream& lowest() { return tls ? beast::get_lowest_layer(*tls) : plain; }
  /// Calls f with the stream requests go over (TLS or plain).
  template <class F>
  auto with(F&& f) {
    if (tls) return f(*tls);
    return f(plain);
  }

  ClientResponse read_response() {
    http::response_parser<http::string_body> parser;
    parser.body_limit(64 * 1024 * 1024);
    auto ec = with([&](auto& s) {
      return run_bounded(ioc, lowest(), timeout, [&](auto h) { http::async_read(s, buffer, parser, h); });
    });
    if (ec) throw std::runtime_error("http read: " + ec.message());
    auto res = parser.release();
    ClientResponse out;
    out.status = static_cast<int>(res.result_int());
    out.body = res.body();
    for (const auto& f : res)
      out.headers[lower(std::string_view(f.name_string().data(), f.name_string().size()))] = std::string(f.value());
    return out;
  }
};

HttpClient::HttpClient(const std::string& host, std::uint16_t port, std::chrono::milliseconds timeout,
                       const ClientTls& tls)
    : impl_(std::make_unique<Impl>()) {
  auto& im = *impl_;
  im.timeout = timeout;
  im.host = host;
  if (tls.enabled) {
    im.ctx.emplace(client_context(tls, host));
    im.tls.emplace(im.ioc, *im.ctx);
    set_sni(*im.tls, host);
  }
  tcp::resolver resolver(im.ioc);
  auto results = resolver.resolve(host, std::to_string(port));
  im.lowest().expires_after(timeout);
  im.lowest().connect(results);
  if (im.tls) {
    auto ec = run_bounded(im.ioc, im.lowest(), timeout,
                          [&](auto h) { im.tls->async_handshake(net::ssl::stream_base::client, h); });
    if (ec) throw std::runtime_error(tls_error("tls handshake", ec));
  }
}

HttpClient::~HttpClient() {
  beast::error_code ec;
  impl_->lowest().socket().shutdown(tcp::socket::shutdown_both, ec);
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
  auto& im = *impl_;
  auto ec = im.with([&](auto& s) {
    return run_bounded(im.ioc, im.lowest(), im.timeout, [&](auto h) { http::async_write(s, req, h); });
  });
  return im.after_write(ec);
}

void HttpClient::set_header(const std::string& name, const std::string& value) {
  if (value.empty()) {
    impl_->headers.erase(name);
  } else {
    impl_->headers[name] = value;
  }
}

ClientResponse HttpClient::raw(const std::string& bytes) {
  auto& im = *impl_;
  auto ec = im.with([&](auto& s) {
    return run_bounded(im.ioc, im.lowest(), im.timeout, [&](auto h) { net::async_write(s, net::buffer(bytes), h); });
  });
  return im.after_write(ec);
}

// ---------------------------------------------------------------- WebSocket
struct WsClient::Impl : std::enable_shared_from_this<WsClient::Impl> {
  net::io_context ioc;
  net::strand<net::io_context::executor_type> strand{net::make_strand(ioc)};
  std::optional<net::ssl::context> ctx;
  std::optional<websocket::stream<beast::tcp_stream>> plain;  // one of the two is set
  std::optional<websocket::stream<TlsStream>> tls;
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

  /// Calls f with the WebSocket stream (over TLS or plain TCP).
  template <class F>
  auto with(F&& f) {
    if (tls) return f(*tls);
    return f(*plain);
  }
  beast::tcp_stream& lowest() { return tls ? beast::get_lowest_layer(*tls) : beast::get_lowest_layer(*plain); }

  void do_read() {
    with([&](auto& ws) {
      ws.async_read(buffer, [self = shared_from_this(), &ws](beast::error_code ec, std::size_t) {
        std::lock_guard lk(self->mu);
        if (ec) {
          self->done = true;
          if (ws.reason().code != websocket::close_code::none || ec == websocket::error::closed)
            self->close_code = static_cast<int>(ws.reason().code);
          self->cv.notify_all();
          return;
        }
        self->inbox.push_back(beast::buffers_to_string(self->buffer.data()));
        self->buffer.consume(self->buffer.size());
        self->cv.notify_all();
        net::post(self->strand, [self] { self->do_read(); });
      });
    });
  }
  void do_write() {
    writing = true;
    with([&](auto& ws) {
      ws.binary(outbox.front().second);
      ws.async_write(net::buffer(outbox.front().first), [self = shared_from_this()](beast::error_code ec, std::size_t) {
        self->outbox.pop_front();
        self->writing = false;
        if (!ec && !self->outbox.empty()) self->do_write();
      });
    });
  }
};

WsClient::WsClient(const std::string& host, std::uint16_t port, const std::string& target,
                   std::chrono::milliseconds timeout, const std::map<std::string, std::string>& headers,
                   const ClientTls& tls)
    : impl_(std::make_shared<Impl>()) {
  auto& im = *impl_;
  if (tls.enabled) {
    im.ctx.emplace(client_context(tls, host));
    im.tls.emplace(im.strand, *im.ctx);
    set_sni(im.tls->next_layer(), host);
  } else {
    im.plain.emplace(im.strand);
  }
  im.with([&](auto& ws) {
    ws.set_option(websocket::stream_base::decorator([headers](websocket::request_type& req) {
      for (const auto& [k, v] : headers) req.set(k, v);
    }));
  });
  tcp::resolver resolver(im.ioc);
  auto results = resolver.resolve(host, std::to_string(port));
  auto& tcp_layer = im.lowest();
  tcp_layer.expires_after(timeout);
  tcp_layer.connect(results);
  // small frames go out at once, not behind the last one's ACK (Nagle)
  beast::error_code nd;
  tcp_layer.socket().set_option(tcp::no_delay(true), nd);
  if (im.tls) {
    beast::error_code hs = net::error::would_block;
    im.tls->next_layer().async_handshake(net::ssl::stream_base::client, [&](beast::error_code ec) { hs = ec; });
    im.ioc.run();
    im.ioc.restart();
    if (hs) throw std::runtime_error(tls_error("tls handshake", hs));
  }
  websocket::response_type res;
  beast::error_code result = net::error::would_block;
  im.with([&](auto& ws) {
    ws.async_handshake(res, host + ":" + std::to_string(port), target, [&](beast::error_code ec) { result = ec; });
  });
  im.ioc.run();
  if (result) {
    if (result == websocket::error::upgrade_declined)
      throw std::runtime_error("websocket handshake: " + std::to_string(res.result_int()) + " " + res.body());
    throw std::runtime_error("websocket handshake: " + result.message());
  }
  tcp_layer.expires_never();
  im.with([&](auto& ws) { ws.set_option(websocket::stream_base::timeout::suggested(beast::role_type::client)); });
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
  net::post(im.strand, [self = impl_] {
    beast::error_code ec;
    self->lowest().socket().close(ec);
    self->work.reset();
  });
  if (im.thread.joinable()) im.thread.join();
}

void WsClient::send(const std::string& text) {
  net::post(impl_->strand, [self = impl_, text] {
    self->outbox.emplace_back(text, false);
    if (!self->writing) self->do_write();
  });
}

void WsClient::send_binary(const std::string& bytes) {
  net::post(impl_->strand, [self = impl_, bytes] {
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
  net::post(impl_->strand, [self = impl_, p] {
    auto finish = [self, p](beast::error_code) { p->set_value(); };
    self->with([&](auto& ws) {
      if (self->writing || !ws.is_open()) {
        p->set_value();
        return;
      }
      ws.async_close(websocket::close_code::normal, finish);
    });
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
