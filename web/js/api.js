// REST calls of PROTOCOL.md section 4: volumes, their details, and full-quality renders of a view.
const API_ROOT = "/api/v1";

async function errorText(response) {
  try {
    const body = await response.json();
    if (body?.error?.message) return `${response.status} ${body.error.code}: ${body.error.message}`;
  } catch {
    // Not a JSON error body; the status says enough.
  }
  return `${response.status} ${response.statusText}`;
}

async function getJson(path) {
  const response = await fetch(API_ROOT + path, { headers: { Accept: "application/json" } });
  if (!response.ok) throw new Error(await errorText(response));
  return response.json();
}

export function listVolumes() {
  return getJson("/volumes").then((body) => body.volumes ?? []);
}

export function volumeDetails(id) {
  return getJson(`/volumes/${encodeURIComponent(id)}`);
}

// Renders `view` (a view description, as in a session's state) of `volume`; resolves to an image Blob.
export async function renderView(volume, view, format = "png") {
  const body = { ...view, volume, format };
  if (format === "jpeg") body.quality = 100;
  const response = await fetch(`${API_ROOT}/render`, {
    method: "POST",
    headers: { "Content-Type": "application/json" },
    body: JSON.stringify(body),
  });
  if (!response.ok) throw new Error(await errorText(response));
  return response.blob();
}
