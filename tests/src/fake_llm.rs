//! An in-process OpenAI-compatible chat-completions server for tests: it answers from a script
//! (then from a responder function), records every request, and can be slow or wrong on purpose.

use std::collections::VecDeque;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// One scripted response.
#[derive(Debug, Clone)]
pub struct Scripted {
    pub status: u16,
    pub headers: Vec<(String, String)>,
    pub body: String,
    pub delay: Duration,
}

impl Scripted {
    /// A normal chat completion whose message content is `content`.
    pub fn ok(content: &str) -> Self {
        let body = serde_json::json!({
            "id": "test", "object": "chat.completion",
            "choices": [{ "index": 0, "message": { "role": "assistant", "content": content }, "finish_reason": "stop" }],
            "usage": { "prompt_tokens": 10, "completion_tokens": 20 },
        });
        Self {
            status: 200,
            headers: vec![("Content-Type".into(), "application/json".into())],
            body: body.to_string(),
            delay: Duration::ZERO,
        }
    }

    /// An Ollama `/api/chat` reply whose message content is `content`.
    pub fn ollama(content: &str) -> Self {
        let body = serde_json::json!({
            "model": "m", "created_at": "2026-12-21T00:00:00Z",
            "message": { "role": "assistant", "content": content }, "done": true,
            "prompt_eval_count": 10, "eval_count": 20,
        });
        Self::status(200, &body.to_string())
    }

    /// A streamed (server-sent events) completion.
    pub fn stream(chunks: &[&str]) -> Self {
        let mut body = String::new();
        for c in chunks {
            body.push_str(&format!("data: {}\n\n", serde_json::json!({ "choices": [{ "delta": { "content": c } }] })));
        }
        body.push_str("data: [DONE]\n\n");
        Self { status: 200, headers: vec![("Content-Type".into(), "text/event-stream".into())], body, delay: Duration::ZERO }
    }

    pub fn status(status: u16, body: &str) -> Self {
        Self { status, headers: vec![("Content-Type".into(), "application/json".into())], body: body.into(), delay: Duration::ZERO }
    }

    pub fn header(mut self, k: &str, v: &str) -> Self {
        self.headers.push((k.into(), v.into()));
        self
    }

    pub fn delay(mut self, d: Duration) -> Self {
        self.delay = d;
        self
    }
}

#[derive(Debug, Clone)]
pub struct Recorded {
    /// The request's path (`/v1/chat/completions`, `/api/chat`).
    pub path: String,
    pub headers: Vec<(String, String)>,
    pub body: serde_json::Value,
}

impl Recorded {
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers.iter().find(|(k, _)| k.eq_ignore_ascii_case(name)).map(|(_, v)| v.as_str())
    }

    /// Every message's text, joined.
    pub fn text(&self) -> String {
        self.body["messages"]
            .as_array()
            .map(|m| m.iter().filter_map(|m| m["content"].as_str()).collect::<Vec<_>>().join("\n"))
            .unwrap_or_default()
    }
}

type Responder = dyn Fn(&str, &serde_json::Value) -> Scripted + Send + Sync;

pub struct FakeLlm {
    pub url: String,
    script: Arc<Mutex<VecDeque<Scripted>>>,
    requests: Arc<Mutex<Vec<Recorded>>>,
    stop: Arc<AtomicBool>,
    addr: std::net::SocketAddr,
}

impl FakeLlm {
    /// Starts on a free loopback port; requests beyond the script are answered by `responder`.
    pub fn start(responder: impl Fn(&serde_json::Value) -> Scripted + Send + Sync + 'static) -> Self {
        Self::start_routed(move |_, body| responder(body))
    }

    /// [`FakeLlm::start`] with a responder that also sees the request's path.
    pub fn start_routed(responder: impl Fn(&str, &serde_json::Value) -> Scripted + Send + Sync + 'static) -> Self {
        let listener = TcpListener::bind("127.0.0.1:0").expect("bind loopback");
        let addr = listener.local_addr().expect("addr");
        let script: Arc<Mutex<VecDeque<Scripted>>> = Arc::default();
        let requests: Arc<Mutex<Vec<Recorded>>> = Arc::default();
        let stop = Arc::new(AtomicBool::new(false));
        let responder: Arc<Responder> = Arc::new(responder);
        {
            let (script, requests, stop) = (script.clone(), requests.clone(), stop.clone());
            std::thread::spawn(move || {
                for conn in listener.incoming() {
                    if stop.load(Ordering::SeqCst) {
                        break;
                    }
                    let Ok(conn) = conn else { continue };
                    let (script, requests, responder) = (script.clone(), requests.clone(), responder.clone());
                    std::thread::spawn(move || serve(conn, &script, &requests, responder.as_ref()));
                }
            });
        }
        Self { url: format!("http://{addr}/v1"), script, requests, stop, addr }
    }

    pub fn push(&self, s: Scripted) {
        self.script.lock().expect("lock").push_back(s);
    }

    pub fn requests(&self) -> Vec<Recorded> {
        self.requests.lock().expect("lock").clone()
    }

    pub fn count(&self) -> usize {
        self.requests.lock().expect("lock").len()
    }
}

impl Drop for FakeLlm {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        // Wake the accept loop so it sees the flag.
        let _ = TcpStream::connect(self.addr);
    }
}

fn serve(conn: TcpStream, script: &Mutex<VecDeque<Scripted>>, requests: &Mutex<Vec<Recorded>>, responder: &Responder) {
    let mut reader = BufReader::new(match conn.try_clone() {
        Ok(c) => c,
        Err(_) => return,
    });
    let mut headers = Vec::new();
    let mut line = String::new();
    if reader.read_line(&mut line).unwrap_or(0) == 0 {
        return;
    }
    let path = line.split_whitespace().nth(1).unwrap_or("/").to_string();
    loop {
        line.clear();
        if reader.read_line(&mut line).unwrap_or(0) == 0 {
            return;
        }
        let l = line.trim_end();
        if l.is_empty() {
            break;
        }
        if let Some((k, v)) = l.split_once(':') {
            headers.push((k.trim().to_string(), v.trim().to_string()));
        }
    }
    let len =
        headers.iter().find(|(k, _)| k.eq_ignore_ascii_case("content-length")).and_then(|(_, v)| v.parse::<usize>().ok()).unwrap_or(0);
    let mut body = vec![0u8; len];
    if reader.read_exact(&mut body).is_err() {
        return;
    }
    let body: serde_json::Value = serde_json::from_slice(&body).unwrap_or(serde_json::Value::Null);
    let reply = script.lock().ok().and_then(|mut s| s.pop_front()).unwrap_or_else(|| responder(&path, &body));
    if let Ok(mut r) = requests.lock() {
        r.push(Recorded { path, headers, body });
    }
    std::thread::sleep(reply.delay);
    let mut out = format!("HTTP/1.1 {} X\r\nContent-Length: {}\r\nConnection: close\r\n", reply.status, reply.body.len());
    for (k, v) in &reply.headers {
        out.push_str(&format!("{k}: {v}\r\n"));
    }
    out.push_str("\r\n");
    out.push_str(&reply.body);
    let mut conn = conn;
    let _ = conn.write_all(out.as_bytes());
    let _ = conn.flush();
}
