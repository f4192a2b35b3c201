// Entry point of the web client: signs in when the server asks for it, then starts the client and exposes a
// read-only view for inspection.
import { UnveilClient } from "./client.js";
import { ensureSignedIn, signOut } from "./sign_in.js";

const caller = await ensureSignedIn(document);
const userLabel = document.getElementById("signed-in-user");
userLabel.textContent = `${caller.user} (${caller.role})`;
const signOutButton = document.getElementById("sign-out-button");
signOutButton.hidden = caller.auth !== "tokens";
signOutButton.addEventListener("click", async () => {
  await signOut();
  window.location.reload();
});
const client = new UnveilClient();
window.unveil = client.inspection();
window.unveilCaller = caller;
