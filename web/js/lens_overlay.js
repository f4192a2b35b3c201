// Draws the lens outline over the frame in session pixels, so that it moves before the next frame arrives.
export class LensOverlay {
  constructor(svg) {
    this.svg = svg;
    this.outline = svg.querySelector(".lens-outline");
    this.centerDot = svg.querySelector(".lens-center");
    this.viewWidth = 0;
    this.viewHeight = 0;
  }

  // The overlay uses the session's pixel grid, stretched like the frame is, so both always line up.
  setViewSize(width, height) {
    if (width === this.viewWidth && height === this.viewHeight) return;
    this.viewWidth = width;
    this.viewHeight = height;
    this.svg.setAttribute("viewBox", `0 0 ${width} ${height}`);
    this.svg.setAttribute("preserveAspectRatio", "none");
  }

  // lens: { centerPx: [x, y], radiusPx, mode: "open" | "pending" } or null to hide.
  show(lens) {
    if (!lens) {
      this.outline.setAttribute("r", "0");
      this.centerDot.setAttribute("r", "0");
      this.svg.dataset.lens = "none";
      return;
    }
    const [x, y] = lens.centerPx;
    this.outline.setAttribute("cx", x.toFixed(2));
    this.outline.setAttribute("cy", y.toFixed(2));
    this.outline.setAttribute("r", Math.max(0, lens.radiusPx).toFixed(2));
    this.outline.classList.toggle("pending", lens.mode === "pending");
    this.centerDot.setAttribute("cx", x.toFixed(2));
    this.centerDot.setAttribute("cy", y.toFixed(2));
    this.centerDot.setAttribute("r", lens.mode === "open" ? "2" : "0");
    this.svg.dataset.lens = lens.mode;
  }
}
