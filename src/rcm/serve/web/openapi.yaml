openapi: 3.0.3
info:
  title: rcm serve
  version: 0.1.0
  description: >
    Image matching over HTTP with RCM (Lu & Du, ECCV 2024) and classical and
    learned baselines; the JSON API behind `rcm serve`'s page (docs/serve.md).
    Every error answer (status 400 or more) is an Error object. Every answer
    carries X-Request-Id, which the server's log repeats.
paths:
  /api/match:
    post:
      summary: Match two images with one method
      requestBody:
        required: true
        content:
          multipart/form-data:
            schema:
              type: object
              required: [image0, image1]
              properties:
                image0: {type: string, format: binary, description: "PNG, JPEG, BMP, PNM, WebP or TIFF"}
                image1: {type: string, format: binary}
                method: {type: string, enum: [rcm, rcm-lite, sift, orb, akaze, alike-n, alike-l], description: "one the server offers (GET /api/methods); default its first"}
                precision: {type: string, enum: [fp32, bf16], default: fp32, description: RCM only}
                resize: {type: string, default: none, description: "'none' or the long side in pixels (32 to the server's max_resize)"}
                max_keypoints: {type: integer, default: 2048, description: "RCM: source keypoints kept"}
                max_features: {type: integer, default: 4096, description: "SIFT, ORB, ALIKE: features per image"}
                match_threshold: {type: number, minimum: 0, maximum: 1, description: "RCM: coarse match threshold; default the weights' calibrated value"}
                max_fine_std: {type: number, minimum: 0, description: "RCM: fine-stage bound; default the weights' own; 0 keeps every match"}
                ratio: {type: number, default: 0.8, description: "SIFT, ORB, AKAZE: Lowe's ratio"}
                ransac: {type: string, enum: [homography, fundamental, none], default: homography}
                ransac_threshold: {type: number, default: 3, description: pixels}
      responses:
        "200":
          description: The matches, as `rcm match --output FILE.json` writes them, and more
          headers:
            Server-Timing: {schema: {type: string}, description: "total;dur=MILLISECONDS"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/MatchAnswer"}
        "400": {$ref: "#/components/responses/Error"}
        "405": {$ref: "#/components/responses/Error"}
        "413": {$ref: "#/components/responses/Error"}
        "415": {$ref: "#/components/responses/Error"}
        "500": {$ref: "#/components/responses/Error"}
        "503":
          description: The queue is full; try again after Retry-After seconds
          headers:
            Retry-After: {schema: {type: integer}}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Error"}
  /api/methods:
    get:
      summary: The methods offered, the request fields, their defaults and the limits
      responses:
        "200":
          description: ok
          content:
            application/json:
              schema:
                type: object
                properties:
                  methods: {type: array, items: {type: object, properties: {name: {type: string}, rcm: {type: boolean}, weights: {type: string}}}}
                  fields: {type: array, items: {type: string}}
                  defaults: {type: object}
                  limits: {type: object, properties: {max_pixels: {type: integer}, max_resize: {type: integer}, max_keypoints: {type: integer}}}
                  max_upload_bytes: {type: integer}
  /api/examples:
    get:
      summary: The example pairs the server knows (Debian's opencv-doc images)
      responses:
        "200":
          description: ok
          content:
            application/json:
              schema:
                type: object
                properties:
                  examples:
                    type: array
                    items: {type: object, properties: {id: {type: integer}, name: {type: string}, images: {type: array, items: {type: string}}, urls: {type: array, items: {type: string}}}}
  /api/examples/{pair}/{image}:
    get:
      summary: One image of an example pair
      parameters:
        - {name: pair, in: path, required: true, schema: {type: integer}}
        - {name: image, in: path, required: true, schema: {type: integer, enum: [0, 1]}}
      responses:
        "200": {description: the image file, content: {image/png: {}, image/jpeg: {}}}
        "404": {$ref: "#/components/responses/Error"}
  /healthz:
    get:
      summary: Liveness and load
      responses:
        "200":
          description: ok
          content:
            application/json:
              schema:
                type: object
                properties:
                  status: {type: string, enum: [ok]}
                  running: {type: integer}
                  waiting: {type: integer}
                  workers: {type: integer}
                  queue: {type: integer}
components:
  responses:
    Error:
      description: The request was refused or failed; the message says why
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
  schemas:
    Error:
      type: object
      required: [error, status]
      properties:
        error: {type: string}
        status: {type: integer}
        request_id: {type: string}
    MatchAnswer:
      type: object
      properties:
        request_id: {type: string}
        method: {type: string}
        image0: {type: string, description: the upload's file name, sanitised}
        image1: {type: string}
        size0: {type: array, items: {type: integer}, description: "[width, height]"}
        size1: {type: array, items: {type: integer}}
        num_matches: {type: integer}
        matches: {type: array, items: {type: array, items: {type: number}, minItems: 5, maxItems: 5}, description: "[x0, y0, x1, y1, confidence] in the given images' pixels, (0, 0) the centre of the top-left pixel"}
        switched: {type: boolean, description: "RCM: the view switcher made image 1 the source"}
        switch_probability: {type: number}
        source_image: {type: integer, enum: [0, 1]}
        num_source_keypoints: {type: integer}
        source_keypoints: {type: array, items: {type: array, items: {type: number}}, description: "keypoints of the source image (classical methods: image 0)"}
        ransac:
          type: object
          properties:
            model: {type: string, enum: [homography, fundamental, none]}
            threshold: {type: number}
            success: {type: boolean}
            matrix: {type: array, nullable: true, items: {type: array, items: {type: number}}, description: "H (x1 ~ H x0) or F (x1' F x0 = 0)"}
            num_inliers: {type: integer}
            inliers: {type: array, items: {type: integer, enum: [0, 1]}}
        options: {type: object}
        timings:
          type: object
          properties:
            queue_s: {type: number}
            decode_s: {type: number}
            load_s: {type: number}
            match_s: {type: number}
            ransac_s: {type: number}
            total_s: {type: number}
