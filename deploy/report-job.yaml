# endobridge reports on a Kubernetes cluster: an Indexed Job, one pod per recording, each pod
# one stateless `endobridge report` (the same as one systemd instance of
# endobridge-report@.service). The recordings and the reports live on a shared volume; the
# list of recordings is a file on it, one path a line, and pod k reports line k+1. The daemon
# configuration (a ConfigMap) names the scene the sessions were recorded on, and its cache on
# the volume (made once by `endobridge bake`, so that no pod bakes):
#   kubectl create configmap endobridge-config --from-file=endobridge.toml
#   ls /sessions/*.mcap > /sessions/list.txt        # on the volume
#   kubectl apply -f deploy/report-job.yaml         # with completions = lines in the list
#   kubectl wait --for=condition=complete job/endobridge-reports --timeout=1h
# then the summary table from the reports the pods wrote (each reused, none assessed again):
#   endobridge report /sessions --out /sessions/reports --csv /sessions/reports/summary.csv
# Image: any with the endobridge binary at /usr/bin/endobridge and, for nodes without a GPU,
# Debian's mesa-vulkan-drivers and libvulkan1 (lavapipe; WGPU_BACKEND=vulkan). None is
# published by the project yet: build one from the release binary.
apiVersion: batch/v1
kind: Job
metadata:
  name: endobridge-reports
  labels:
    app.kubernetes.io/name: endobridge-report
spec:
  completionMode: Indexed
  completions: 100          # the number of lines in /sessions/list.txt
  parallelism: 8            # pods at once: one core each is plenty
  backoffLimitPerIndex: 1   # a recording that fails twice is left failed; the others go on
  maxFailedIndexes: 100
  template:
    metadata:
      labels:
        app.kubernetes.io/name: endobridge-report
    spec:
      restartPolicy: Never
      securityContext:
        runAsNonRoot: true
        runAsUser: 65532
        fsGroup: 65532
      containers:
        - name: report
          image: endobridge:latest
          command: ["/bin/sh", "-c"]
          args:
            - >-
              f="$(sed -n "$((JOB_COMPLETION_INDEX + 1))p" /sessions/list.txt)" &&
              test -n "$f" &&
              exec /usr/bin/endobridge report --config /etc/endobridge/endobridge.toml --out /sessions/reports "$f"
          env:
            - name: WGPU_BACKEND
              value: vulkan
            - name: XDG_CACHE_HOME
              value: /tmp/cache
          resources:
            requests:
              cpu: "1"
              memory: 512Mi
            limits:
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: sessions
              mountPath: /sessions
            - name: tmp
              mountPath: /tmp
            - name: config
              mountPath: /etc/endobridge
              readOnly: true
      volumes:
        - name: config
          configMap:
            name: endobridge-config
        - name: sessions
          persistentVolumeClaim:
            claimName: endobridge-sessions
        - name: tmp
          emptyDir: {}
