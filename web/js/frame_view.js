// Shows the session's frames on a canvas: decodes each JPEG off the main thread, always draws the newest.
import { parseFrameMessage } from "./frame_header.js";

export class FrameView {
  // onDrawn(header) runs after each frame reaches the canvas; accept(header) may turn a frame away unseen.
  constructor(canvas, { onDrawn, onBadFrame, accept } = {}) {
    this.canvas = canvas;
    this.context = canvas.getContext("2d", { alpha: false });
    this.onDrawn = onDrawn;
    this.onBadFrame = onBadFrame;
    this.accept = accept;
    this.decoding = false;
    this.waiting = null; // the newest message that arrived during a decode; older ones are skipped
    this.ready = null; // a decoded frame waiting for the next animation frame
    this.drawScheduled = false;
    this.framesDrawn = 0;
    this.framesSkipped = 0;
    this.lastHeader = null;
    this.cleared = 0; // counts clear(): a decode that began before one is dropped
  }

  submit(buffer) {
    let frame;
    try {
      frame = parseFrameMessage(buffer);
    } catch (error) {
      this.onBadFrame?.(error);
      return;
    }
    if (this.accept && !this.accept(frame)) return;
    if (this.decoding) {
      if (this.waiting) this.framesSkipped++;
      this.waiting = frame;
      return;
    }
    this.decode(frame);
  }

  async decode(frame) {
    this.decoding = true;
    const cleared = this.cleared;
    try {
      // createImageBitmap decodes on a worker thread of the browser; the main thread only waits.
      const bitmap = await createImageBitmap(new Blob([frame.jpeg], { type: "image/jpeg" }));
      if (cleared !== this.cleared) {
        bitmap.close();
        return;
      }
      if (this.ready) {
        this.ready.bitmap.close();
        this.framesSkipped++;
      }
      this.ready = { header: frame, bitmap };
      this.scheduleDraw();
    } catch (error) {
      this.onBadFrame?.(error);
    } finally {
      this.decoding = false;
      const next = this.waiting;
      this.waiting = null;
      if (next) this.decode(next);
    }
  }

  scheduleDraw() {
    if (this.drawScheduled) return;
    this.drawScheduled = true;
    requestAnimationFrame(() => {
      this.drawScheduled = false;
      this.draw();
    });
  }

  // Blanks the canvas and forgets the frames on their way (the volume they show has left the screen).
  clear() {
    this.cleared++;
    this.waiting = null;
    if (this.ready) this.ready.bitmap.close();
    this.ready = null;
    this.lastHeader = null;
    this.context.fillStyle = "#000";
    this.context.fillRect(0, 0, this.canvas.width, this.canvas.height);
  }

  // Resizing the canvas and drawing happen in one task, so the old picture stays until the new one replaces it.
  draw() {
    const ready = this.ready;
    if (!ready) return;
    this.ready = null;
    const { header, bitmap } = ready;
    const width = header.viewWidth || bitmap.width;
    const height = header.viewHeight || bitmap.height;
    if (this.canvas.width !== width || this.canvas.height !== height) {
      this.canvas.width = width;
      this.canvas.height = height;
    }
    this.context.imageSmoothingEnabled = true;
    this.context.imageSmoothingQuality = "high";
    this.context.drawImage(bitmap, 0, 0, width, height);
    bitmap.close();
    this.framesDrawn++;
    this.lastHeader = header;
    this.onDrawn?.(header);
  }
}
