// The Swagger UI page at /docs (service/api/routes/apidocs.py): the server's schema, deep links, try-it-out.
"use strict";
window.ui = SwaggerUIBundle({url: "/openapi.json", dom_id: "#swagger-ui", deepLinking: true,
  presets: [SwaggerUIBundle.presets.apis]});
