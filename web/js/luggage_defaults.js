// Screener mode's defaults from bag to bag: the transfer-function preset the screener picked is kept for the next
// bags (and the next visit, in local storage); a bag's scanner, flight and time of scan as one line.
const STORAGE_KEY = "unveil.screener.preset";
// The server opens a calibrated scan with the luggage palette at its materials: that choice needs no command.
export const SCAN_PRESET = "luggage";

function stored() {
  try {
    return localStorage.getItem(STORAGE_KEY);
  } catch {
    return null; // storage refused (private mode, a sandbox): kept for this page only
  }
}

export class PresetMemory {
  constructor() {
    this.chosen = stored(); // a preset name (PROTOCOL.md 3.3, or SCAN_PRESET), or null: the server's default
  }

  remember(name) {
    this.chosen = name;
    try {
      localStorage.setItem(STORAGE_KEY, name);
    } catch {
      // kept for this page only
    }
  }

  // The transfer function to send after a bag's volume opens, or null to keep the server's default for it.
  transferFunction() {
    if (!this.chosen || this.chosen === SCAN_PRESET) return null;
    return { preset: this.chosen };
  }
}

function utc(ms) {
  return `${new Date(ms).toISOString().replace("T", " ").slice(0, 16)} UTC`;
}

// "Scanner CT-3 · flight LH123 · scanned 2026-12-14 09:30 UTC", what the bag's metadata says of it, or null.
export function bagMetadataText(bag) {
  const m = bag?.metadata ?? {};
  const parts = [];
  if (m.scanner) parts.push(`Scanner ${m.scanner}`);
  if (m.flight) parts.push(`flight ${m.flight}`);
  if (Number.isFinite(m.scanTimeMs)) parts.push(`scanned ${utc(m.scanTimeMs)}`);
  if (parts.length === 0) return null;
  const text = parts.join(" · ");
  return text[0].toUpperCase() + text.slice(1);
}
