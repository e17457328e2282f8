// WebSocket client messages and upgrade parameters (server/ws_session): the JSON message parser,
// the /ws?since= query and the Origin check.
#include "fuzz_util.h"
#include "vitrine/server/ws_session.h"

VITRINE_FUZZ_TARGET([](const std::string& text) {
  vitrine::server::OriginAllowed(text, "127.0.0.1:8080", {});
  vitrine::server::OriginAllowed(text, text, {"http://museum.example"});
  try {
    vitrine::server::ParseSinceParameter(text);
  } catch (const vitrine::InputError&) {
  }
  vitrine::server::ParseClientMessage(text);
})
