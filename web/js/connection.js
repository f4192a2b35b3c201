// The WebSocket session (PROTOCOL.md section 5): connects, reconnects with back-off, numbers and paces commands.

// Below the server's 200 commands per second, so that a burst never gets the session closed.
const COMMANDS_PER_SECOND = 120;
const COMMAND_BURST = 40;
// The server's closes when the sign-in the session was opened with ends (PROTOCOL.md 5.1): its token revoked, its
// login signed out or expired. No reconnection: the sign-in is gone.
const SIGN_IN_ENDED_CODE = 1008;
const SIGN_IN_ENDED_REASONS = new Set(["token revoked", "signed out", "login expired"]);

export class SessionConnection {
  // handlers: { onStatus(status, detail), onOpen(), onMessage(json), onFrame(arrayBuffer), onClose(event),
  //             onSignInEnded(reason) }: reason is the server's, one of SIGN_IN_ENDED_REASONS
  constructor(url, handlers, { minRetryMs = 250, maxRetryMs = 4000 } = {}) {
    this.url = url;
    this.handlers = handlers;
    this.minRetryMs = minRetryMs;
    this.maxRetryMs = maxRetryMs;
    this.retryMs = minRetryMs;
    this.socket = null;
    this.nextId = 1;
    this.sentAt = new Map(); // command id -> performance.now() when it was sent
    this.lastIdByType = new Map();
    this.outbox = [];
    this.tokens = COMMAND_BURST;
    this.tokensAt = performance.now();
    this.drainTimer = 0;
    this.retryTimer = 0;
    this.connections = 0;
    this.stopped = false;
  }

  get isOpen() {
    return this.socket?.readyState === WebSocket.OPEN;
  }

  connect() {
    this.stopped = false;
    clearTimeout(this.retryTimer);
    this.handlers.onStatus?.(this.connections === 0 ? "connecting" : "reconnecting", "connecting…");
    const socket = new WebSocket(this.url);
    socket.binaryType = "arraybuffer";
    this.socket = socket;
    socket.addEventListener("open", () => {
      if (socket !== this.socket) return;
      this.connections++;
      this.retryMs = this.minRetryMs;
      this.outbox.length = 0;
      this.handlers.onStatus?.("open", "connected");
      this.handlers.onOpen?.();
    });
    socket.addEventListener("message", (event) => {
      if (socket !== this.socket) return;
      if (typeof event.data === "string") {
        let message;
        try {
          message = JSON.parse(event.data);
        } catch {
          console.warn("unveil: a reply that is not JSON", event.data);
          return;
        }
        this.handlers.onMessage?.(message);
      } else {
        this.handlers.onFrame?.(event.data);
      }
    });
    socket.addEventListener("close", (event) => {
      if (socket !== this.socket) return;
      this.socket = null;
      this.outbox.length = 0;
      this.handlers.onClose?.(event);
      if (event.code === SIGN_IN_ENDED_CODE && SIGN_IN_ENDED_REASONS.has(event.reason)) {
        this.stopped = true;
        this.handlers.onSignInEnded?.(event.reason);
        return;
      }
      if (!this.stopped) this.scheduleReconnect(event);
    });
    // An error is always followed by a close event, which does the reconnecting.
    socket.addEventListener("error", () => {});
  }

  scheduleReconnect(event) {
    const delay = this.retryMs;
    this.retryMs = Math.min(this.maxRetryMs, this.retryMs * 2);
    const why = event.reason ? `${event.reason} (${event.code})` : `connection lost (${event.code})`;
    this.handlers.onStatus?.("reconnecting", `${why}; retrying in ${(delay / 1000).toFixed(1)} s`);
    this.retryTimer = setTimeout(() => this.connect(), delay);
  }

  // Closes for good (no reconnection).
  stop() {
    this.stopped = true;
    clearTimeout(this.retryTimer);
    this.socket?.close(1000, "client closed");
  }

  // Sends one command; returns its id, or null when the connection is not open (the command is lost).
  send(type, fields = {}) {
    if (!this.isOpen) return null;
    const id = this.nextId++;
    const text = JSON.stringify({ type, id, ...fields });
    this.lastIdByType.set(type, id);
    this.outbox.push({ id, text });
    this.drain();
    return id;
  }

  lastIdOf(type) {
    return this.lastIdByType.get(type) ?? 0;
  }

  // The most commands that may go out right now without exceeding the pace.
  refillTokens() {
    const now = performance.now();
    this.tokens = Math.min(COMMAND_BURST, this.tokens + ((now - this.tokensAt) / 1000) * COMMANDS_PER_SECOND);
    this.tokensAt = now;
  }

  hasBacklog() {
    return this.outbox.length > 0;
  }

  drain() {
    this.refillTokens();
    while (this.outbox.length > 0 && this.tokens >= 1 && this.isOpen) {
      const { id, text } = this.outbox.shift();
      this.tokens -= 1;
      this.sentAt.set(id, performance.now());
      this.socket.send(text);
    }
    if (this.outbox.length > 0 && !this.drainTimer) {
      const waitMs = Math.ceil(((1 - this.tokens) / COMMANDS_PER_SECOND) * 1000);
      this.drainTimer = setTimeout(() => {
        this.drainTimer = 0;
        this.drain();
      }, Math.max(waitMs, 1));
    }
  }

  // Milliseconds from sending the newest command at or below `lastCommandId` until now; forgets older ones.
  latencyUpTo(lastCommandId) {
    let newest = -1;
    let sentAt = 0;
    for (const [id, at] of this.sentAt) {
      if (id <= lastCommandId) {
        if (id > newest) {
          newest = id;
          sentAt = at;
        }
        this.sentAt.delete(id);
      }
    }
    return newest < 0 ? null : performance.now() - sentAt;
  }
}
