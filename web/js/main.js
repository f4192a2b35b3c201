// Entry point of the web client: starts it once the page is parsed and exposes a read-only view for inspection.
import { UnveilClient } from "./client.js";

const client = new UnveilClient();
window.unveil = client.inspection();
