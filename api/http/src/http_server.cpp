// Beast server: listener -> http_session (keep-alive loop) -> websocket_session on upgrade. Callback style
// with do_x/on_x pairs, every session on its own strand, as in Beast's example/advanced/server. With TLS
// configured the sessions run over beast::ssl_stream (after example/advanced/server-flex): the same session
// templates over the plain or the TLS stream, so OpenSSL's headers stay in this file.
#include <fleetd/api/http_server.hpp>

#include <boost/asio/dispatch.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/ssl/context.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/asio/thread_pool.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/core/detect_ssl.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <stdexcept>
#include <thread>
#include <type_traits>
#include <unordered_map>

#include <pthread.h>

namespace fleetd::api {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;
using beast::error_code;

namespace {

using PlainStream = beast::tcp_stream;
using TlsStream = beast::ssl_stream<beast::tcp_stream>;
template <class S>
constexpr bool is_tls = std::is_same_v<S, TlsStream>;

/// A live connection the server can ask to end at shutdown.
class Session {
 public:
  virtual ~Session() = default;
  virtual void shutdown() = 0;     // polite: close frame / finish the response in flight
  virtual void force_close() = 0;  // the grace time is over: close the socket
  /// Called by the server's sweep every fraction of the read timeout: a session past its deadline closes.
  virtual void sweep(std::chrono::steady_clock::time_point /*now*/) {}
};

std::string lower(std::string_view s) {
  std::string out(s);
  for (auto& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

/// The router's view of a request; `body` is moved in (the request is not needed after).
Request to_request(const http::request<http::string_body>& req, std::string body) {
  Request r;
  r.method = method_from_string(std::string_view(req.method_string().data(), req.method_string().size()));
  r.target = std::string(req.target());
  auto q = r.target.find('?');
  // as received: a %2F inside a segment is not a separator (the router decodes each parameter after matching)
  r.path = std::string(std::string_view(r.target).substr(0, q));
  if (q != std::string::npos) r.query = parse_query(std::string_view(r.target).substr(q + 1));
  auto ct = req[http::field::content_type];
  std::string_view media(ct.data(), ct.size());
  media = media.substr(0, media.find(';'));
  while (!media.empty() && media.back() == ' ') media.remove_suffix(1);
  r.content_type = lower(media);
  r.origin = std::string(req[http::field::origin]);
  r.authorization = std::string(req[http::field::authorization]);
  r.body = std::move(body);
  return r;
}

http::response<http::string_body> to_beast(Response res, unsigned version, bool keep_alive) {
  http::response<http::string_body> out{static_cast<http::status>(res.status), version};
  out.set(http::field::server, "fleetd");
  out.set(http::field::content_type, res.content_type);
  for (const auto& [k, v] : res.headers) out.set(k, v);
  out.keep_alive(keep_alive);
  out.body() = std::move(res.body);
  out.prepare_payload();
  return out;
}

}  // namespace

struct HttpServer::Impl {
  ServerOptions opt;
  const Router& router;
  RequestObserver observer;
  // declared before the io_context: sessions destroyed with its handlers still leave() the registry
  mutable std::mutex mu;
  std::condition_variable cv;
  std::unordered_map<std::uint64_t, std::weak_ptr<Session>> sessions;
  net::io_context ioc;
  // after the io_context: destroyed (joined) before it; stop() joins it before it stops the io_context
  std::optional<net::thread_pool> handlers;
  Router::Offload offload;               // onto `handlers`; empty when the I/O threads run the handlers
  std::optional<net::ssl::context> ssl;  // set by start() when TLS is configured
  tcp::acceptor acceptor{net::make_strand(ioc)};
  std::vector<std::thread> threads;
  std::optional<net::executor_work_guard<net::io_context::executor_type>> work;
  std::atomic<bool> stopping{false};
  std::atomic<std::uint64_t> next_id{1};

  Impl(ServerOptions o, const Router& r, RequestObserver obs)
      : opt(std::move(o)), router(r), observer(std::move(obs)),
        ioc(static_cast<int>(std::max<std::size_t>(1, opt.threads))) {}

  // HTTP sessions keep a deadline instead of arming Beast's per-operation timer on every read and write (a
  // timer queue insert and cancel each, about 7 % of a mission submission's instructions); this sweep closes
  // the ones past it.
  net::steady_timer sweeper{ioc};
  void arm_sweep() {
    const auto period = std::clamp<std::chrono::steady_clock::duration>(
        opt.read_timeout / 4, std::chrono::milliseconds(25), std::chrono::seconds(1));
    sweeper.expires_after(period);
    sweeper.async_wait([this](error_code ec) {
      if (ec || stopping) return;
      std::vector<std::shared_ptr<Session>> live;
      {
        std::lock_guard lk(mu);
        live.reserve(sessions.size());
        for (auto& [id, w] : sessions)
          if (auto s = w.lock()) live.push_back(std::move(s));
      }
      const auto now = std::chrono::steady_clock::now();
      for (auto& s : live) s->sweep(now);
      arm_sweep();
    });
  }

  void report_error(const std::string& what) const {
    if (opt.on_error) opt.on_error(what);
  }

  /// One I/O thread: an exception that escapes a handler is reported and the thread carries on.
  void run_thread() {
    pthread_setname_np(pthread_self(), "fleetd-io");
    for (;;) {
      try {
        ioc.run();
        return;
      } catch (const std::exception& e) {
        report_error(std::string("exception in an I/O handler: ") + e.what());
      } catch (...) {
        report_error("unknown exception in an I/O handler");
      }
    }
  }

  std::uint64_t enrol(const std::shared_ptr<Session>& s) {
    auto id = next_id++;
    std::lock_guard lk(mu);
    sessions.emplace(id, s);
    return id;
  }
  void leave(std::uint64_t id) {
    std::lock_guard lk(mu);
    sessions.erase(id);
    cv.notify_all();
  }

  void do_accept();
  void on_accept(error_code ec, tcp::socket socket);
};

namespace {

// ---------------------------------------------------------------- WebSocket session
template <class Stream>
class WsSession final : public Session, public WsConnection, public std::enable_shared_from_this<WsSession<Stream>> {
  using std::enable_shared_from_this<WsSession<Stream>>::shared_from_this;

 public:
  WsSession(Stream&& stream, HttpServer::Impl* srv, const WsOpen& open, Request req)
      : ws_(std::move(stream)), srv_(srv), open_(open), req_(std::move(req)) {
    remote_ = endpoint_text();
  }

  void run(http::request<http::string_body> upgrade) {
    ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
    ws_.set_option(websocket::stream_base::decorator(
        [](websocket::response_type& res) { res.set(http::field::server, "fleetd"); }));
    ws_.read_message_max(srv_->opt.ws_message_limit);
    upgrade_ = std::move(upgrade);
    ws_.async_accept(upgrade_, beast::bind_front_handler(&WsSession::on_accept, shared_from_this()));
  }

  bool send(std::string text) override {
    if (finished_.load() || close_requested_.load()) return false;
    if (queued_.fetch_add(1) >= srv_->opt.ws_queue_limit) {
      queued_.fetch_sub(1);
      // a client this far behind is dropped: what is queued is abandoned, not drained
      abandon_ = true;
      close(1008, "write queue full");
      return false;
    }
    net::post(ws_.get_executor(), [self = shared_from_this(), t = std::move(text)]() mutable {
      self->queue_.push_back(std::move(t));
      if (!self->writing_ && !self->closing_) self->do_write();
    });
    return true;
  }

  void close(std::uint16_t code, std::string reason) override {
    if (close_requested_.exchange(true)) return;
    net::post(ws_.get_executor(), [self = shared_from_this(), code, r = std::move(reason)]() mutable {
      self->close_reason_ = websocket::close_reason(static_cast<websocket::close_code>(code), r);
      if (!self->writing_) self->do_close();
    });
  }

  void shutdown() override { close(1001, "server shutting down"); }
  void force_close() override {
    net::post(ws_.get_executor(), [self = shared_from_this()] {
      error_code ec;
      beast::get_lowest_layer(self->ws_).socket().close(ec);
    });
  }
  [[nodiscard]] std::uint64_t id() const override { return id_; }
  [[nodiscard]] std::string remote() const override { return remote_; }

 private:
  std::string endpoint_text() {
    error_code ec;
    auto ep = beast::get_lowest_layer(ws_).socket().remote_endpoint(ec);
    if (ec) return "?";
    return ep.address().to_string() + ":" + std::to_string(ep.port());
  }

  void on_accept(error_code ec) {
    if (ec) return;
    id_ = srv_->enrol(shared_from_this());
    if (srv_->stopping) {
      handlers_ = {};
      opened_ = true;
      close(1001, "server shutting down");
      do_read();
      return;
    }
    if (!srv_->offload) return opened(open_(req_, shared_from_this()));
    // open_ may wait for shared state (fleetd's kernel, for an operator's snapshot): on a handler thread.
    // Nothing is read until it has returned; what it sends meanwhile is queued on the strand as usual.
    srv_->offload([self = shared_from_this(), ex = ws_.get_executor()] {
      WsHandlers h;
      bool failed = false;
      try {
        h = self->open_(self->req_, self);
      } catch (const std::exception& e) {
        failed = true;
        self->srv_->report_error(std::string("exception opening a WebSocket session: ") + e.what());
      } catch (...) {
        failed = true;
        self->srv_->report_error("unknown exception opening a WebSocket session");
      }
      if (failed) self->close(1011, "internal error");
      net::dispatch(ex, [self, h = std::move(h)]() mutable { self->opened(std::move(h)); });
    });
  }

  void opened(WsHandlers h) {
    handlers_ = std::move(h);
    opened_ = true;
    do_read();
  }

  void do_read() { ws_.async_read(buffer_, beast::bind_front_handler(&WsSession::on_read, shared_from_this())); }

  void on_read(error_code ec, std::size_t) {
    if (ec) return finish();
    std::string text = beast::buffers_to_string(buffer_.data());
    buffer_.consume(buffer_.size());
    if (!ws_.got_text()) {
      // both protocols are JSON text; a binary frame is refused and ignored like any other bad message
      send(
          R"({"type":"error","code":"binary_frame","message":"binary frames are not accepted; send JSON in a text frame"})");
    } else if (handlers_.on_message && !closing_) {
      try {
        handlers_.on_message(text);
      } catch (const std::exception& e) {
        // a bug behind the protocol: the session ends, the daemon does not
        srv_->report_error(std::string("WebSocket message on ") + req_.path + ": " + e.what());
        send(R"({"type":"error","code":"internal","message":"internal error"})");
        close(1011, "internal error");
      } catch (...) {
        srv_->report_error("WebSocket message on " + req_.path + ": unknown exception");
        close(1011, "internal error");
      }
    }
    do_read();
  }

  void do_write() {
    writing_ = true;
    ws_.text(true);
    ws_.async_write(net::buffer(queue_.front()), beast::bind_front_handler(&WsSession::on_write, shared_from_this()));
  }

  void on_write(error_code ec, std::size_t) {
    queue_.pop_front();
    queued_.fetch_sub(1);
    writing_ = false;
    if (ec || closing_) return;  // on error the read side fails too and finishes the session
    // a requested close goes out after the frames queued before it (cancel, stop), unless abandoned
    if (!queue_.empty() && !abandon_) return do_write();
    if (close_reason_) do_close();
  }

  void do_close() {
    if (closing_) return;
    closing_ = true;
    ws_.async_close(*close_reason_, [self = shared_from_this()](error_code) {
      // the pending read completes with websocket::error::closed once the peer answers (or the timeout)
    });
  }

  void finish() {
    if (finished_.exchange(true)) return;
    if (opened_) {
      if (handlers_.on_close) handlers_.on_close();
      srv_->leave(id_);
    }
    handlers_ = {};
  }

  websocket::stream<Stream> ws_;
  beast::flat_buffer buffer_;
  HttpServer::Impl* srv_;
  const WsOpen& open_;
  Request req_;
  http::request<http::string_body> upgrade_;
  WsHandlers handlers_;
  std::deque<std::string> queue_;
  std::atomic<std::size_t> queued_{0};
  std::atomic<bool> close_requested_{false}, finished_{false}, abandon_{false};
  std::optional<websocket::close_reason> close_reason_;
  bool writing_ = false, closing_ = false, opened_ = false;
  std::uint64_t id_ = 0;
  std::string remote_;
};

// ---------------------------------------------------------------- HTTP session
template <class Stream>
class HttpSession final : public Session, public std::enable_shared_from_this<HttpSession<Stream>> {
  using std::enable_shared_from_this<HttpSession<Stream>>::shared_from_this;

 public:
  HttpSession(tcp::socket&& socket, HttpServer::Impl* srv) requires(!is_tls<Stream>)
      : stream_(std::move(socket)), ex_(stream_.get_executor()), srv_(srv) {}
  HttpSession(tcp::socket&& socket, HttpServer::Impl* srv) requires(is_tls<Stream>)
      : stream_(std::move(socket), *srv->ssl), ex_(stream_.get_executor()), srv_(srv) {}

  void run() {
    id_ = srv_->enrol(shared_from_this());
    if constexpr (is_tls<Stream>) {
      net::dispatch(stream_.get_executor(), beast::bind_front_handler(&HttpSession::do_detect, shared_from_this()));
    } else {
      net::dispatch(stream_.get_executor(), beast::bind_front_handler(&HttpSession::do_read, shared_from_this()));
    }
  }

  void shutdown() override {
    net::post(ex_, [self = shared_from_this()] {
      if (self->upgraded_) return;
      if (self->writing_ || self->awaiting_) {  // the answer in flight still goes out, then the socket closes
        self->close_after_write_ = true;
        return;
      }
      error_code ec;
      self->lowest().socket().shutdown(tcp::socket::shutdown_both, ec);
      self->lowest().close();
    });
  }

  void force_close() override {
    net::post(ex_, [self = shared_from_this()] {
      if (!self->upgraded_) self->lowest().close();
    });
  }

  void sweep(std::chrono::steady_clock::time_point now) override {
    if (!expired(now)) return;
    net::post(ex_, [self = shared_from_this()] {
      if (self->upgraded_ || !self->expired(std::chrono::steady_clock::now())) return;  // it read or wrote meanwhile
      error_code ec;
      self->lowest().socket().close(ec);  // the pending read or write ends with operation_aborted
    });
  }

  ~HttpSession() override { srv_->leave(id_); }

 private:
  beast::tcp_stream& lowest() { return beast::get_lowest_layer(stream_); }

  // ---- TLS: what arrives first must be a TLS handshake; both steps are bounded by the read deadline
  void do_detect() {
    arm_deadline();
    beast::async_detect_ssl(lowest(), buffer_, beast::bind_front_handler(&HttpSession::on_detect, shared_from_this()));
  }

  void on_detect(error_code ec, bool tls) {
    deadline_.store(0);
    if (ec) return;  // closed, or the sweep closed a client that sent nothing
    if (!tls) {
      // plain HTTP on the TLS port: a plain answer says so, then the connection ends (nothing is routed)
      auto res = to_beast(
          error_response(400, "tls_required", "this port speaks HTTPS only: use https:// (wss:// for WebSockets)"), 11,
          false);
      response_ = std::make_shared<http::response<http::string_body>>(std::move(res));
      writing_ = true;
      arm_deadline();
      http::async_write(lowest(), *response_, [self = shared_from_this()](error_code, std::size_t) {
        self->writing_ = false;
        self->deadline_.store(0);
        error_code ignored;
        self->lowest().socket().shutdown(tcp::socket::shutdown_send, ignored);
      });
      return;
    }
    if constexpr (is_tls<Stream>) {
      arm_deadline();
      stream_.async_handshake(net::ssl::stream_base::server, buffer_.data(),
                              beast::bind_front_handler(&HttpSession::on_handshake, shared_from_this()));
    }
  }

  void on_handshake(error_code ec, std::size_t used) {
    deadline_.store(0);
    if (ec) return;  // a failed or abandoned handshake: the connection ends, nothing was read
    buffer_.consume(used);
    do_read();
  }

  void do_read() {
    if (srv_->stopping) return close_send();
    parser_.emplace();
    parser_->body_limit(srv_->opt.body_limit);
    parser_->header_limit(16 * 1024);
    arm_deadline();  // the whole request (and the keep-alive wait before it) within read_timeout
    http::async_read(stream_, buffer_, *parser_, beast::bind_front_handler(&HttpSession::on_read, shared_from_this()));
  }

  void on_read(error_code ec, std::size_t) {
    deadline_.store(0);  // an asynchronous route's answer has no deadline of the client's
    if (ec == http::error::end_of_stream) return close_send();
    if (ec == http::error::body_limit) {
      // the header was read: count the refusal under its method like any other response
      Request r;
      const auto& h = parser_->get();
      r.method = method_from_string(std::string_view(h.method_string().data(), h.method_string().size()));
      r.target = std::string(h.target());
      r.path = r.target.substr(0, r.target.find('?'));
      if (srv_->observer) srv_->observer(r, "unmatched", 413, 0.0);
      return reply(error_response(413, "payload_too_large",
                                  "the body exceeds the limit of " + std::to_string(srv_->opt.body_limit) + " bytes"),
                   h.version(), false);
    }
    if (ec == beast::error::timeout || ec == net::error::operation_aborted || ec == net::error::connection_reset ||
        ec == net::error::eof || ec == net::ssl::error::stream_truncated)
      return;
    if (ec) return reply(error_response(400, "bad_request", "malformed HTTP request: " + ec.message()), 11, false);

    auto started = std::chrono::steady_clock::now();
    auto req = parser_->release();
    if (websocket::is_upgrade(req)) return upgrade(std::move(req));

    // the answer may come later from another thread (an asynchronous route): the session reads nothing
    // more until it has written it
    auto r = std::make_shared<Request>(to_request(req, std::move(req.body())));
    r->later = [srv = srv_](std::function<void()> f) { net::post(srv->ioc, std::move(f)); };
    awaiting_ = true;
    srv_->router.dispatch_async(
        *r,
        [self = shared_from_this(), r, started, version = req.version(),
         keep = req.keep_alive()](Router::Result result) mutable {
          // inline when already on the session's strand (a synchronous route), else queued to it
          net::dispatch(self->ex_, [self, r, started, version, keep, res = std::move(result)]() mutable {
            self->awaiting_ = false;
            double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
            if (self->srv_->observer) self->srv_->observer(*r, res.route, res.response.status, secs);
            self->reply(std::move(res.response), version, keep && !self->srv_->stopping && !self->close_after_write_);
          });
        },
        srv_->offload);
  }

  void upgrade(http::request<http::string_body> req) {
    Request r = to_request(req, req.body());
    auto m = srv_->router.match_websocket(r);
    if (!m) return reply(error_response(404, "not_found", "no WebSocket route for " + r.path), req.version(), false);
    if (srv_->stopping)
      return reply(error_response(503, "shutting_down", "the server is shutting down"), req.version(), false);
    if (auto refused = srv_->router.admit_upgrade(r, m->route)) {
      if (srv_->observer) srv_->observer(r, m->route, refused->status, 0.0);
      return reply(*refused, req.version(), false);
    }
    if (!srv_->offload) {
      auto refused = (*m->check)(r);
      return upgrade_checked(std::move(req), std::move(r), *m->open, std::move(refused));
    }
    // the route's check may wait for shared state (fleetd's kernel: is there such a robot?): on a handler
    // thread, then back on this session's strand
    awaiting_ = true;
    srv_->offload([self = shared_from_this(), req = std::move(req), r = std::move(r), check = m->check,
                   open = m->open]() mutable {
      std::optional<Response> refused;
      try {
        refused = (*check)(r);
      } catch (const std::exception& e) {
        self->srv_->report_error(std::string("exception in a WebSocket route's check: ") + e.what());
        refused = error_response(503, "unavailable", "the upgrade could not be checked; try again");
      } catch (...) {
        self->srv_->report_error("unknown exception in a WebSocket route's check");
        refused = error_response(503, "unavailable", "the upgrade could not be checked; try again");
      }
      net::dispatch(self->ex_,
                    [self, req = std::move(req), r = std::move(r), open, refused = std::move(refused)]() mutable {
                      self->awaiting_ = false;
                      self->upgrade_checked(std::move(req), std::move(r), *open, std::move(refused));
                    });
    });
  }

  void upgrade_checked(http::request<http::string_body> req, Request r, const WsOpen& open,
                       std::optional<Response> refused) {
    if (refused) return reply(*refused, req.version(), false);
    if (srv_->stopping)
      return reply(error_response(503, "shutting_down", "the server is shutting down"), req.version(), false);
    lowest().expires_never();
    upgraded_ = true;  // the stream moves to the WebSocket session; this one only waits to be destroyed
    auto ws = std::make_shared<WsSession<Stream>>(std::move(stream_), srv_, open, std::move(r));
    ws->run(std::move(req));
  }

  void reply(Response res, unsigned version, bool keep_alive) {
    response_ = std::make_shared<http::response<http::string_body>>(to_beast(std::move(res), version, keep_alive));
    writing_ = true;
    arm_deadline();  // a client that does not read its answer is closed like one that does not send
    http::async_write(stream_, *response_, beast::bind_front_handler(&HttpSession::on_write, shared_from_this()));
  }

  void on_write(error_code ec, std::size_t) {
    writing_ = false;
    deadline_.store(0);
    bool keep = response_->keep_alive();
    response_.reset();
    if (ec) return;
    if (!keep || close_after_write_) return close_send();
    do_read();
  }

  void close_send() {
    if constexpr (is_tls<Stream>) {
      // close_notify first; the peer's answer (or the sweep, at the read deadline) ends the connection
      arm_deadline();
      stream_.async_shutdown([self = shared_from_this()](error_code) {
        self->deadline_.store(0);
        error_code ignored;
        self->lowest().socket().close(ignored);
      });
    } else {
      error_code ec;
      stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
    }
  }

  void arm_deadline() {
    deadline_.store((std::chrono::steady_clock::now() + srv_->opt.read_timeout).time_since_epoch().count());
  }
  [[nodiscard]] bool expired(std::chrono::steady_clock::time_point now) const {
    const auto d = deadline_.load();
    return d != 0 && now.time_since_epoch().count() > d;
  }

  Stream stream_;
  net::any_io_executor ex_;  // the session's strand (stream_ is moved out at an upgrade)
  beast::flat_buffer buffer_{8192};
  HttpServer::Impl* srv_;
  // steady_clock ticks after which the read or write in progress is abandoned; 0: none in progress. Set on
  // the session's strand, read by the server's sweep from any thread.
  std::atomic<std::chrono::steady_clock::rep> deadline_{0};
  std::optional<http::request_parser<http::string_body>> parser_;
  std::shared_ptr<http::response<http::string_body>> response_;
  bool writing_ = false, awaiting_ = false, close_after_write_ = false, upgraded_ = false;
  std::uint64_t id_ = 0;
};

}  // namespace

void HttpServer::Impl::do_accept() {
  acceptor.async_accept(net::make_strand(ioc), beast::bind_front_handler(&Impl::on_accept, this));
}

void HttpServer::Impl::on_accept(error_code ec, tcp::socket socket) {
  if (stopping || !acceptor.is_open()) return;
  if (!ec) {
    // Small frames go out at once. With Nagle's algorithm a frame sent while the last one is unacknowledged
    // waits for that ACK, which the peer may delay 40 ms (a robot's reply right behind a re-plan's actions)
    error_code nd;
    socket.set_option(tcp::no_delay(true), nd);
    if (ssl) {
      std::make_shared<HttpSession<TlsStream>>(std::move(socket), this)->run();
    } else {
      std::make_shared<HttpSession<PlainStream>>(std::move(socket), this)->run();
    }
  }
  do_accept();
}

HttpServer::HttpServer(ServerOptions options, const Router& router, RequestObserver observer)
    : impl_(std::make_unique<Impl>(std::move(options), router, std::move(observer))) {}

HttpServer::~HttpServer() { stop(); }

void HttpServer::start() {
  auto& im = *impl_;
  if (im.opt.tls_cert_file.empty() != im.opt.tls_key_file.empty())
    throw std::runtime_error("TLS needs both a certificate file and a key file");
  if (!im.opt.tls_cert_file.empty()) {
    im.ssl.emplace(net::ssl::context::tls_server);
    im.ssl->set_options(net::ssl::context::default_workarounds | net::ssl::context::no_sslv2 |
                        net::ssl::context::no_sslv3 | net::ssl::context::no_tlsv1 | net::ssl::context::no_tlsv1_1 |
                        net::ssl::context::single_dh_use);
    error_code ec;
    im.ssl->use_certificate_chain_file(im.opt.tls_cert_file, ec);
    if (ec) throw std::runtime_error("TLS certificate '" + im.opt.tls_cert_file + "': " + ec.message());
    im.ssl->use_private_key_file(im.opt.tls_key_file, net::ssl::context::pem, ec);
    if (ec) throw std::runtime_error("TLS key '" + im.opt.tls_key_file + "': " + ec.message());
    if (SSL_CTX_check_private_key(im.ssl->native_handle()) != 1)
      throw std::runtime_error("TLS key '" + im.opt.tls_key_file + "' does not match the certificate '" +
                               im.opt.tls_cert_file + "'");
  }
  auto address = net::ip::make_address(im.opt.address);
  tcp::endpoint ep{address, im.opt.port};
  im.acceptor.open(ep.protocol());
  im.acceptor.set_option(net::socket_base::reuse_address(true));
  im.acceptor.bind(ep);
  im.acceptor.listen(net::socket_base::max_listen_connections);
  if (im.opt.handler_threads > 0) {
    im.handlers.emplace(im.opt.handler_threads);
    im.offload = [&im](std::function<void()> job) { net::post(*im.handlers, std::move(job)); };
  }
  im.work.emplace(im.ioc.get_executor());
  im.do_accept();
  im.arm_sweep();
  for (std::size_t i = 0; i < std::max<std::size_t>(1, im.opt.threads); ++i)
    im.threads.emplace_back([&im] { im.run_thread(); });
}

std::uint16_t HttpServer::port() const {
  error_code ec;
  auto ep = impl_->acceptor.local_endpoint(ec);
  return ec ? 0 : ep.port();
}

std::size_t HttpServer::connection_count() const {
  std::lock_guard lk(impl_->mu);
  return impl_->sessions.size();
}

void HttpServer::stop() {
  auto& im = *impl_;
  if (im.stopping.exchange(true)) return;
  if (im.threads.empty()) return;
  net::post(im.acceptor.get_executor(), [&im] {
    error_code ec;
    im.acceptor.close(ec);
  });
  std::vector<std::shared_ptr<Session>> live;
  {
    std::lock_guard lk(im.mu);
    for (auto& [id, w] : im.sessions)
      if (auto s = w.lock()) live.push_back(std::move(s));
  }
  for (auto& s : live) s->shutdown();
  live.clear();
  auto drained = [&](std::chrono::milliseconds within) {
    std::unique_lock lk(im.mu);
    return im.cv.wait_for(lk, within, [&] { return im.sessions.empty(); });
  };
  if (!drained(im.opt.shutdown_grace)) {
    {
      std::lock_guard lk(im.mu);
      for (auto& [id, w] : im.sessions)
        if (auto s = w.lock()) live.push_back(std::move(s));
    }
    for (auto& s : live) s->force_close();
    live.clear();
    drained(std::chrono::milliseconds(500));
  }
  if (im.handlers) im.handlers->join();  // handlers still running answer (their sessions are closed by now)
  im.work.reset();
  im.ioc.stop();
  for (auto& t : im.threads)
    if (t.joinable()) t.join();
  im.threads.clear();
}

}  // namespace fleetd::api
